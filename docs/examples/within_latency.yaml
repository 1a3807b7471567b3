# The defaults' search held to issue 11's latency target (docs/perception.md, "The audio path's
# latency, and the face that leads the speech"): `python bench/choose_defaults.py --criterion latency`,
# the best worst-level F1 among the settings whose audio path's median latency from the evidence is at
# most 0.5 s at every noise level, chosen on the home family's training seeds 101-200 (there: F1 0.886 /
# 0.867 / 0.850 / 0.814, latency 0.18 / 0.20 / 0.27 / 0.49 s). Held out (seeds 1-20): F1 0.851 / 0.829 /
# 0.803 / 0.762 at none / low / mid / high, the latency 0.09 / 0.17 / 0.24 / 0.48 s. Not the defaults:
# it misses the F1 targets (0.90 at low, 0.80 at high) that they meet.
#   ioi eval TRACES --settings docs/examples/within_latency.yaml
format: ioi-settings
version: 1
perception:
  delta_l_deg: 15.0
  metric: cosine
  yaw_max_deg: 35.0
  pitch_max_deg: 30.0
  h_on: 0.0
  h_off: 1.5
  f_on: 0.6
  f_off: 0.5
  s_on: 0.0
  s_off: 0.2
  f_gap: 0.1
  s_gap: 0.0
  f_lead_on: off
  f_lead_slack: 0.0
  min_speech_prob: 0.3
  pose_tau_s: 0.2
  gaze_target: nearest
  address_hold_s: 0.0
spec:
  delta_v: 0.0
  delta_away: 2.0
  delta_close: 3.0
