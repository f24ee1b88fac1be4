"""Foundation: the contracts' data layout, errors, physics, the plugin registry, metrics, provenance, strict YAML.
Imports nothing else of the rig.
"""
