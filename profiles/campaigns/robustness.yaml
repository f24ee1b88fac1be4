# Monte Carlo over the plant's tolerances: is each controller's tracking robust to the cylinder it meets?
# 200 plants (Latin hypercube) × DRC, ARC, ARNNC, arnnc_plus and the PID baseline × seeds 1-3 = 3000 runs of the
# paper's 0.25 Hz case (40 s), each judged by that profile's criteria (1.5× / 2× the paper's DRC figures):
# summary.md gives each controller's pass fraction, its s1rms median and p95 and, plant by plant, how often it is at
# or below the PID; fig_distribution.png the spread, fig_s1rms_mm_vs_*.png the sensitivity to each tolerance.
# The payload is not declared to any controller (a bench would not know it).
# Hypercube seeds: 2026 here, never used to design or tune arnnc_plus (issue 21 tuned on seed 7, checked designs on
# seeds 11 and 2019 — 2019 was this file's seed before).
schema_version: 1
name: robustness
description: "Monte Carlo over plant tolerances: friction ±50 %, dead volumes ±30 %, supply 5-7 bar, payload 0-3 kg, spool 250-500 Hz, valve flow shape ±15 %"
profiles: [../paper/sine_025hz.yaml]
controllers: [drc, arc, arnnc, arnnc_plus, baseline]
seeds: [1, 2, 3]
sweep:
  lhs:
    n: 200
    seed: 2026
    params:
      friction_factor:            # Coulomb and static, both directions, together (one seal)
        uniform: [0.5, 1.5]
        scales: [plant.params.fc_ext_n, plant.params.fc_ret_n, plant.params.fs_ext_n, plant.params.fs_ret_n]
      dead_volume_a_factor: {uniform: [0.7, 1.3], scales: [plant.params.v0a_m3]}
      dead_volume_b_factor: {uniform: [0.7, 1.3], scales: [plant.params.v0b_m3]}
      plant.params.ps_pa: {uniform: [5.0e+5, 7.0e+5]}
      plant.payload_kg: {uniform: [0.0, 3.0]}
      plant.params.spool_hz: {uniform: [250.0, 500.0]}
      flow_shape_factor: {uniform: [0.85, 1.15], scales: [plant.params.shape_exp]}
