schema_version: 1
name: step
description: "Case I: smoothed step ±90 mm, 8 s period, 1 s septic transitions (paper Fig. 4, Table 3; docs/experiments.md, A17)"
duration_s: 48
seed: 1
reference:
  kind: smoothed_step
  amplitude_m: 0.09
  period_s: 8.0
  rise_start_s: 1.0
  fall_start_s: 5.0
  transition_s: 1.0
plant:
  preset: faithful
  payload_kg: 0
controller:
  name: baseline
  # The readings the study chose (rig study profiles/paper/study.yaml; README "Results"): A26, the Coulomb term
  # of the friction model at the reference velocity, for the paper's three controllers.
  params:
    drc: {friction_at_reference: true}
    arc: {friction_at_reference: true}
    arnnc: {friction_at_reference: true}
metrics:
  window_s: 12
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 0.9668 / 2.3513 mm).
criteria:
  s1rms_mm: {max: 1.45}
  s1m_mm: {max: 4.7}
