schema_version: 1
name: sine_025hz
description: "Case II-b: 90 sin(0.5πt − 0.5π) mm (0.25 Hz), free load (paper Fig. 6, Table 3)"
duration_s: 40
seed: 1
reference:
  kind: sinusoid
  amplitude_m: 0.09
  frequency_hz: 0.25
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
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 0.8539 / 1.8367 mm).
criteria:
  s1rms_mm: {max: 1.28}
  s1m_mm: {max: 3.67}
