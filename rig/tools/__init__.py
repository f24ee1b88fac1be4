"""Tools around the rig: the conformance checkers and the benchmarks."""
