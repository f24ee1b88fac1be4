schema_version: 1
name: identify_multisine
description: >
  Excitation for rig identify: eight sines from 0.05 to 2.4 Hz (harmonics of 0.05 Hz, amplitudes falling with
  frequency), Schroeder phases for a low crest factor, faded in over 2 s; it peaks below ±60 mm about mid-stroke.
  Baseline controller. Run it on the bench (or the sim) and give the run directory to rig identify.
duration_s: 60
seed: 12
reference:
  kind: multisine
  phases: schroeder
  fade_in_s: 2.0
  components:
    - {frequency_hz: 0.05, amplitude_m: 0.018}
    - {frequency_hz: 0.15, amplitude_m: 0.0145}
    - {frequency_hz: 0.35, amplitude_m: 0.011}
    - {frequency_hz: 0.55, amplitude_m: 0.008}
    - {frequency_hz: 0.85, amplitude_m: 0.0063}
    - {frequency_hz: 1.25, amplitude_m: 0.0045}
    - {frequency_hz: 1.75, amplitude_m: 0.0036}
    - {frequency_hz: 2.40, amplitude_m: 0.0027}
controller: {name: baseline}
metrics: {window_s: 12}
