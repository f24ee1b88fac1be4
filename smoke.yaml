schema_version: 1
name: smoke
profiles: [profiles/paper/sine_025hz.yaml]
controllers: [arc, arnnc]
seeds: [1, 2]
overrides: [duration_s=4, metrics.window_s=2]     # the same form as a suite's overrides
sweep:
  grid:
    plant.params.fc_ext_n: [30, 50]
