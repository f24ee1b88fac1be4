schema_version: 1
name: smoke
profiles: [paper/sine_025hz]                     # a shipped name: the file runs from anywhere
controllers: [arc, arnnc]
seeds: [1, 2]
overrides: [duration_s=4, metrics.window_s=2]     # the same form as a suite's overrides
sweep:
  grid:
    plant.params.fc_ext_n: [30, 50]
