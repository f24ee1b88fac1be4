# A slower spool, closer to a real MPYE-5 (docs/plant.md#valve): the Table 2 gains limit-cycle on it (docs/plant.md#presets).
description: "realistic valve (100 Hz spool), every unmodelled effect on (docs/plant.md)"
params:
  spool_hz: 100.0
