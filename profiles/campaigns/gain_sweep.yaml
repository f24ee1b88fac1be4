# The backstepping gains k2 and k3 of ARC and ARNNC on the realistic (100 Hz spool) preset, around the gain set of
# profiles/paper/suite_realistic.yaml (k2 = 200, Coulomb term at the reference velocity): why k2 was lowered from
# Table 2's 1000, and how much margin that choice has. 5 × 4 gain factors × 2 controllers × 2 seeds = 80 runs.
# fig_s1rms_mm_heatmap.png: mean s1rms over k2 × k3 per controller; fig_s1rms_mm_vs_*.png: lines with a band.
schema_version: 1
name: gain_sweep
description: "ARC and ARNNC k2 × k3 on the realistic preset, around the suite_realistic gain set"
profiles: [../paper/sine_025hz.yaml]
controllers: [arc, arnnc]
seeds: [1, 2]
overrides:
  - plant.preset=realistic
  - controller.params.arc.k2=200
  - controller.params.arnnc.k2=200
  - controller.params.arc.friction_at_reference=true
  - controller.params.arnnc.friction_at_reference=true
sweep:
  grid:
    k2_factor: {values: [0.25, 0.5, 1.0, 2.0, 5.0], scales: [controller.params.arc.k2, controller.params.arnnc.k2]}
    k3_factor: {values: [0.5, 1.0, 2.0, 4.0], scales: [controller.params.arc.k3_per_s, controller.params.arnnc.k3_per_s]}
