# rig identify, 2025-01-01T00:00:00.000000Z: fitted to chirp, steps
# relative to the base plant of profiles/identify/chirp.yaml (preset faithful, params {'fc_ext_n': 40.0})
# use: rig run PROFILE --plant-fit plant_fit.yaml (rig suite too), or the plant: section in a station file
plant:
  params:
    fc_ext_n: 43.21  # ± 0.5 (base 40)
    fs_ext_n: 0.000123  # ± 4.5600e-05 (base 50)
    v0a_m3: 2.5e-06  # ± 1.0000e-07 (base 1.0000e-06)
    u_null_v: 0.0  # ± 0 (base 0)
identified:
  utc: '2025-01-01T00:00:00.000000Z'
  recordings:
  - logs/chirp
  - logs/steps
  base:
    source: profiles/identify/chirp.yaml
    preset: faithful
    params:
      fc_ext_n: 40.0
  standard_errors:
    fc_ext_n: 0.5
    fs_ext_n: 4.56e-05
    v0a_m3: 1.0e-07
    u_null_v: 0.0
  not_determined:
    stop_k_n_m: the residuals do not depend on it
  weighted_rms:
    base: 5.4321
    fit: 1.0123
