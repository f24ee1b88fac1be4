schema_version: 1
name: example_plugins
description: "The example plugins together: the state_feedback controller on the linear_cylinder backend"
duration_s: 10
seed: 1
reference: {kind: sinusoid, amplitude_m: 0.05, frequency_hz: 0.25}
backend: {name: linear_cylinder}
controller: {name: state_feedback}
metrics: {window_s: 4}
criteria:
  s1rms_mm: {max: 2}
