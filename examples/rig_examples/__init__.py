"""Example plugins for the rig: one controller and one backend, registered by entry points (see pyproject.toml)."""
