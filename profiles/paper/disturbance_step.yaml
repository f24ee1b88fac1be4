schema_version: 1
name: disturbance_step
description: "Case IV-a: 0.25 Hz sinusoid, 10 mm (0.2 V) step on the potentiometer for 12 <= t < 24 s (paper Fig. 10; A15)"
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
disturbances:
  - kind: sensor_step
    signal: position
    magnitude_m: 0.010
    start_s: 12.0
    end_s: 24.0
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
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 0.8655 / 1.8874 mm).
criteria:
  s1rms_mm: {max: 1.3}
  s1m_mm: {max: 3.77}
