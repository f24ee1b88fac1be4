schema_version: 1
name: load_8kg
description: "Case III-b: 0.25 Hz sinusoid with an 8 kg payload (paper Fig. 9, Table 3; A13, A14)"
duration_s: 40
seed: 1
reference:
  kind: sinusoid
  amplitude_m: 0.09
  frequency_hz: 0.25
  phase_rad: -1.5707963267948966
plant:
  preset: faithful
  payload_kg: 8
controller:
  name: baseline
  # The readings the study chose (rig study profiles/paper/study.yaml; README "Results"): A26, the Coulomb term
  # of the friction model at the reference velocity, for the paper's three controllers.
  params:
    drc: {friction_at_reference: true}
    arc: {friction_at_reference: true}
    arnnc: {friction_at_reference: true}
    # the payload this test bolts on, declared to the controller that uses it (the plant's is plant.payload_kg)
    arnnc_plus: {declared_payload_kg: 8}
metrics:
  window_s: 12
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 1.5386 / 2.706 mm (s1m read as 2.706, docs/experiments.md#table-3)).
criteria:
  s1rms_mm: {max: 2.31}
  s1m_mm: {max: 5.41}
