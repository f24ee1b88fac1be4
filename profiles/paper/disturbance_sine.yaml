schema_version: 1
name: disturbance_sine
description: "Case IV-b: 0.25 Hz sinusoid, 10 mm (0.2 V) 0.5 Hz sine on the potentiometer for 12 <= t < 24 s (paper Fig. 11; A14)"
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
  - kind: sensor_sine
    signal: position
    amplitude_m: 0.010
    frequency_hz: 0.5
    phase_rad: 0.0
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
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 0.8624 / 1.8269 mm).
criteria:
  s1rms_mm: {max: 1.29}
  s1m_mm: {max: 3.65}
