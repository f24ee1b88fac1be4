"""Supervisor and runtime of the servo-pneumatic HIL rig: profiles, the 1 kHz loop, safety, metrics, records, CLI.

The package's layers, bottom up (docs/design.md; the contracts in pyproject.toml): ``rig.core`` ·
``rig.plant`` · ``rig.controllers`` | ``rig.drivers`` · ``rig.profile`` | ``rig.record`` · ``rig.run`` |
``rig.analysis`` · ``rig.batch`` | ``rig.identify`` · ``rig.tools`` · ``rig.cli``.
"""

__version__ = "0.2.0"
