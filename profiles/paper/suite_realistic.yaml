# The Table 2 gains limit-cycle or lock up on a stop with a 100 Hz spool (docs/plant.md#presets). This gain set lowers k2
# 1000 -> 200 (the PL feed-through gain k2·θ̂1/θ1min that tolerates only ~1 ms of lag) and evaluates the Coulomb
# term at the reference velocity (A26 / docs/controllers.md#alternative-p-dot), which removes the +Af/vf spike of ∂p/∂x2 at rest.
schema_version: 1
name: paper_realistic
description: "The eight cases on the realistic preset (100 Hz spool) with the gain set shipped for it (README)"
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
  - plant.preset=realistic
  - controller.params.drc.k2=200
  - controller.params.arc.k2=200
  - controller.params.arnnc.k2=200
  - controller.params.drc.friction_at_reference=true
  - controller.params.arc.friction_at_reference=true
  - controller.params.arnnc.friction_at_reference=true
