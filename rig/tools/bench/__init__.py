"""``rig bench``: speed figures measured side by side in one invocation, as medians of interleaved repeats.

One module per benchmark; :mod:`rig.tools.bench.main` runs the default set."""
