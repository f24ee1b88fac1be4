# The paper's near-ideal valve: 500 Hz spool (spec §1.4, §9). Every other value is the default of
# drivers/plant_params.py:PlantParams (spec §1), which keeps every unmodelled effect of spec §8.2 on.
description: "near-ideal valve (500 Hz spool), all unmodelled effects of spec §8.2 on"
params:
  spool_hz: 500.0
