# rig identify, 2025-01-01T00:00:00.000000Z: fitted to chirp
# relative to the base plant of b.yaml (preset realistic)
# use: rig run PROFILE --plant-fit plant_fit.yaml (rig suite too), or the plant: section in a station file
plant:
  params: {}
identified:
  utc: '2025-01-01T00:00:00.000000Z'
  recordings:
  - logs/chirp
  base:
    source: b.yaml
    preset: realistic
    params: {}
  standard_errors: {}
  not_determined:
    stop_k_n_m: the residuals do not depend on it
  weighted_rms:
    base: 5.4321
    fit: 1.0123
