schema_version: 1
name: sine_05hz
description: "Case II-c: 90 sin(πt − 0.5π) mm (0.5 Hz), free load (paper Fig. 7, Table 3)"
duration_s: 30
seed: 1
reference:
  kind: sinusoid
  amplitude_m: 0.09
  frequency_hz: 0.5
  phase_rad: -1.5707963267948966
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
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 2.6377 / 4.23 mm).
criteria:
  s1rms_mm: {max: 3.96}
  s1m_mm: {max: 8.46}
