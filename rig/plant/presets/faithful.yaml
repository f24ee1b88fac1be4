# The paper's near-ideal valve: 500 Hz spool (docs/plant.md#valve, #presets). Every other value is the default of
# rig/drivers/plant_params.py:PlantParams (docs/plant.md), which keeps on every effect the
# controllers' model lacks (docs/plant.md#what-the-plant-has-that-the-controllers-model-lacks).
description: "near-ideal valve (500 Hz spool), every unmodelled effect on (docs/plant.md)"
params:
  spool_hz: 500.0
