# Best gains of `rig tune profiles/campaigns/tune.yaml` over step, sine_025hz (seeds [1, 2]), tuned with plant.preset=realistic
# Use: rig run PROFILE --set-file best.yaml   or   rig suite SUITE --set-file best.yaml
schema_version: 1
description: "arc: trial #17 (numbered from 0; 40 of 40 trials complete), mean_log s1rms_mm = -0.1235; drc: trial #17 (numbered from 0; 3 of 3 trials complete), mean_log s1rms_mm = -0.1235"
overrides:
  - "controller.params.arc.k2=200"
  - "controller.params.arc.k1_per_s=68.123456789"
  - "controller.params.arc.x=b"
  - "controller.params.drc.k2=5"
  - "controller.params.drc.k1_per_s=3"
