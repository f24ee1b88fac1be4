schema_version: 1
name: paper
description: "The paper's eight comparative experiments (Table 3; docs/experiments.md)"
controllers: [drc, arc, arnnc, arnnc_plus, baseline]
profiles:
  - step.yaml
  - sine_0125hz.yaml
  - sine_025hz.yaml
  - sine_05hz.yaml
  - load_5kg.yaml
  - load_8kg.yaml
  - disturbance_step.yaml
  - disturbance_sine.yaml
