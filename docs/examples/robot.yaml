# Settings for a robot: perception, spec parameters and the ROS node's options in one file
# (docs/perception.md, docs/ros.md).
format: ioi-settings
version: 1
perception:
  min_speech_prob: 0.7
spec:
  delta_t1: 2.0
node:
  robot_frame: base_link
  target: 0,0,1.2
  hark_elevation: false    # a planar array: HARK's bearings only
