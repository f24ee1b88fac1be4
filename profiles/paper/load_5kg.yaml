schema_version: 1
name: load_5kg
description: "Case III-a: 0.25 Hz sinusoid with a 5 kg payload (paper Fig. 8, Table 3; A13, A14)"
duration_s: 40
seed: 1
reference:
  kind: sinusoid
  amplitude_m: 0.09
  frequency_hz: 0.25
  phase_rad: -1.5707963267948966
plant:
  preset: faithful
  payload_kg: 5
controller:
  name: baseline
  # The readings the study chose (rig study profiles/paper/study.yaml; README "Results"): A26, the Coulomb term
  # of the friction model at the reference velocity, for the paper's three controllers.
  params:
    drc: {friction_at_reference: true}
    arc: {friction_at_reference: true}
    arnnc: {friction_at_reference: true}
    # the payload this test bolts on, declared to the controller that uses it (the plant's is plant.payload_kg)
    arnnc_plus: {declared_payload_kg: 5}
metrics:
  window_s: 12
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 1.2565 / 2.3853 mm).
criteria:
  s1rms_mm: {max: 1.88}
  s1m_mm: {max: 4.77}
