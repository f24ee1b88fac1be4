schema_version: 1
name: paper_td30ms
description: "Sensitivity (A24): the TD filter factor h0 = 0.03 s of the usual reading, instead of the rig's 0.01 s, on top of the shipped defaults (docs/readings.md#td-filter-factor)"
controllers: [drc, arc, arnnc, baseline]
profiles:
  - step.yaml
  - sine_0125hz.yaml
  - sine_025hz.yaml
  - sine_05hz.yaml
  - load_5kg.yaml
  - load_8kg.yaml
  - disturbance_step.yaml
  - disturbance_sine.yaml
overrides:
  - controller.params.drc.td_h0_s=0.03
  - controller.params.arc.td_h0_s=0.03
  - controller.params.arnnc.td_h0_s=0.03
