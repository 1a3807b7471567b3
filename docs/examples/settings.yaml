# An example settings file (docs/perception.md, "Settings files"): ioi eval TRACES --settings docs/examples/settings.yaml
format: ioi-settings
version: 1
perception:        # perception settings (PerceptionConfig fields)
  s_on: 0.3
  f_lead_on: off
spec:              # the spec's parameters
  delta_t1: 2.5
