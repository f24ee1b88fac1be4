schema_version: 1
name: paper_friction_at_reference
description: "Sensitivity (A26): the Coulomb term of the controllers' friction model at ẋ1r (docs/controllers.md#alternative-p-dot)"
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
  - controller.params.drc.friction_at_reference=true
  - controller.params.arc.friction_at_reference=true
  - controller.params.arnnc.friction_at_reference=true
