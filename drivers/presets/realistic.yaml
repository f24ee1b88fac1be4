# A slower spool, closer to a real MPYE-5 (spec §1.4): the Table 2 gains limit-cycle on it (spec §9).
description: "realistic valve (100 Hz spool), all unmodelled effects of spec §8.2 on"
params:
  spool_hz: 100.0
