schema_version: 1
name: identify_chirp
description: >
  Excitation for rig identify: a logarithmic sine sweep, 0.1 to 2 Hz over 60 s, ±60 mm about mid-stroke (40 mm
  from each end of the stroke), with the baseline controller. Run it on the bench (or the sim) and give the run
  directory to rig identify.
duration_s: 60
seed: 11
reference: {kind: chirp, amplitude_m: 0.06, f0_hz: 0.1, f1_hz: 2.0, sweep: log}
controller: {name: baseline}
metrics: {window_s: 12}
