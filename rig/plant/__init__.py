"""The simulated cylinder and valve (docs/plant.md): parameters and presets, the numba kernels, re-simulation of
recordings. The controllers never import this package.
"""
