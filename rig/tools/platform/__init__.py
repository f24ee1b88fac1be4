"""``rig doctor``: this machine's platform facts (:mod:`rig.core.host`) and its latency floor (:mod:`.probe`)."""
