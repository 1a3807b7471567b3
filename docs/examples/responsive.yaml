# The defaults' search with the on-delays capped at 0.4 s (docs/perception.md, "The audio
# path's latency, and the face that leads the speech"): `python bench/choose_defaults.py --latency-budget 0.4`, chosen on the
# home family's training seeds. Held out: F1 0.834 / 0.828 / 0.806 / 0.766 at none / low / mid /
# high, the audio path's median latency from the evidence 0.15 / 0.28 / 0.43 / 0.55 s.
#   ioi eval TRACES --settings docs/examples/responsive.yaml
format: ioi-settings
version: 1
perception:
  metric: cosine
  delta_l_deg: 12
  yaw_max_deg: 25
  pitch_max_deg: 40
  f_on: 0.4
  f_gap: 0.1
  f_lead_on: off     # chosen before the face-leads-speech rule existed
  f_off: 0.5
  s_on: 0.1
  s_gap: 0
  s_off: 0.35
  h_off: 1.5
  pose_tau_s: 0.1
  gaze_target: nearest
  address_hold_s: 0
spec:
  delta_v: 0
  delta_away: 2
