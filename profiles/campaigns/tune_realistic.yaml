# Tune ARC's and ARNNC's gains on the realistic (100 Hz spool) preset, starting from the hand-tuned set of
# profiles/paper/suite_realistic.yaml (the first trial of each study). Objective: the mean log s1rms over the
# paper's eight cases (seed 1); a run that ends ERROR counts as 1000 mm. Afterwards the base and the best gains
# are compared on seeds 1-3 (tune_summary.md). Only controller gains are searched: the plant is never tuned.
# Output: best.yaml for `rig suite profiles/paper/suite_realistic.yaml --set-file DIR/best.yaml`.
schema_version: 1
name: tune_realistic
description: "ARC and ARNNC gains on the realistic preset, the eight paper cases"
profiles:
  - ../paper/step.yaml
  - ../paper/sine_0125hz.yaml
  - ../paper/sine_025hz.yaml
  - ../paper/sine_05hz.yaml
  - ../paper/load_5kg.yaml
  - ../paper/load_8kg.yaml
  - ../paper/disturbance_step.yaml
  - ../paper/disturbance_sine.yaml
controllers: [arc, arnnc]
seeds: [1]
overrides:                                   # suite_realistic.yaml's
  - plant.preset=realistic
  - controller.params.arc.k2=200
  - controller.params.arnnc.k2=200
  - controller.params.arc.friction_at_reference=true
  - controller.params.arnnc.friction_at_reference=true
space:
  controller.params.{controller}.k1_per_s: {low: 5, high: 100, log: true}
  controller.params.{controller}.k2: {low: 20, high: 2000, log: true}
  controller.params.{controller}.k3_per_s: {low: 10, high: 1000, log: true}
  controller.params.{controller}.td_h0_s: {low: 0.004, high: 0.04, log: true}
  controller.params.arnnc.lambda_p: {low: 0.05, high: 5, log: true}
  controller.params.arnnc.lambda_q: {low: 5, high: 500, log: true}
objective: {metric: s1rms_mm, aggregate: mean_log, error_penalty: 1000}
trials: 120
sampler: {name: tpe, seed: 0, n_startup_trials: 20}
validate: {seeds: [1, 2, 3]}
