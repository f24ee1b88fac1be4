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
metrics:
  window_s: 12
# Acceptance: 1.5x the s1rms and 2x the s1m of the paper's weakest controller (DRC, Table 3: 1.5386 / 2.706 mm (s1m read as 2.706, docs/experiments.md#table-3)).
criteria:
  s1rms_mm: {max: 2.31}
  s1m_mm: {max: 5.41}
