schema_version: 1
name: paper_theta1min
description: "Sensitivity (A13): θ1 bounds that contain the loaded truth (θ1min = 0.1; 1/9.5 kg = 0.105), on top of the shipped defaults"
controllers: [drc, arc, arnnc, baseline]
profiles:
  - load_5kg.yaml
  - load_8kg.yaml
overrides:
  - controller.params.drc.theta_min=[0.1, -10.5, -7.5, -7.5]
  - controller.params.arc.theta_min=[0.1, -10.5, -7.5, -7.5]
  - controller.params.arnnc.theta_min=[0.1, -10.5, -7.5, -7.5]
