"""The module names of rig 0.1 (a flat ``rig/``), kept importable for one release with a DeprecationWarning.

``import rig.errors`` or ``from rig.check import check_controller`` still work: the old name is the *same* module
object as the new one (so ``issubclass`` against ``rig.errors.InputError`` and ``rig.core.errors.InputError``
agree), or, for a module that was split, a module whose attributes are looked up in its parts. Nothing inside the
rig imports these names; ``tests/test_layout.py`` checks that.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
import warnings

#: old module name -> new module, or the modules its names now live in (looked up in this order)
RENAMED: dict[str, str | tuple[str, ...]] = {
    "rig.contract": "rig.core.contract",
    "rig.errors": "rig.core.errors",
    "rig.physics": "rig.core.physics",
    "rig.registry": "rig.core.registry",
    "rig.metrics": "rig.core.metrics",
    "rig.provenance": "rig.core.provenance",
    "rig.yamlio": "rig.core.yamlio",
    "rig.drivers.plant_params": "rig.plant.params",
    "rig.drivers.plant": "rig.plant.kernels",
    "rig.drivers.resim": "rig.plant.resim",
    "rig.drivers.can_protocol": "rig.drivers.can.protocol",
    "rig.drivers.can_daq": "rig.drivers.can.backend",
    "rig.drivers.emulator": "rig.drivers.can.emulator",
    "rig.drivers.replay": "rig.drivers.can.replay",
    "rig.stations": "rig.profile.stations",
    "rig.reference": "rig.profile.reference",
    "rig.trajectories": "rig.profile.trajectories",
    "rig.records": "rig.record.files",
    "rig.rundir": "rig.record.read",
    "rig.loop": "rig.run.loop",
    "rig.pacing": "rig.run.pacing",
    "rig.buffers": "rig.run.buffers",
    "rig.signals": "rig.run.interrupts",
    "rig.writers": "rig.run.writers",
    "rig.journal": "rig.run.journal",
    "rig.plots": "rig.analysis.plots",
    "rig.compare": "rig.analysis.compare",
    "rig.export": "rig.analysis.export",
    "rig.suite": "rig.batch.suite",
    "rig.campaign_report": "rig.batch.campaign.report",
    "rig.tune": ("rig.batch.tune.runner", "rig.batch.tune.spec", "rig.batch.tune.report"),
    "rig.report": "rig.batch.table3",
    "rig.identify_report": "rig.identify.report",
    "rig.identify_bench": "rig.tools.bench.identify",
    "rig.check": "rig.tools.check",
    "rig.supervisor": ("rig.run.supervisor", "rig.run.plan", "rig.run.session", "rig.run.outcome"),
    "rig.telemetry": ("rig.run.telemetry", "rig.run.live_sender", "rig.run.viewer"),
    "rig.campaign": (
        "rig.batch.campaign.runner",
        "rig.batch.campaign.spec",
        "rig.batch.campaign.sweep",
        "rig.batch.campaign.worker",
        "rig.batch.campaign.cluster",
        "rig.batch.campaign.rows",
    ),
    "rig.study": (
        "rig.batch.study.runner",
        "rig.batch.study.spec",
        "rig.batch.study.signature",
        "rig.batch.study.ranking",
        "rig.batch.study.report",
    ),
    "rig.bench": ("rig.tools.bench.main", "rig.tools.bench.loop", "rig.tools.bench.can", "rig.tools.bench.rerun"),
}


def _warn(old: str, new: str) -> None:
    warnings.warn(
        f"{old} is deprecated and goes in the next release: import {new} instead", DeprecationWarning, stacklevel=3
    )


class _Parts(types.ModuleType):
    """An old module split in several: each attribute from the first part that has it."""

    def __init__(self, name: str, parts: tuple[str, ...]) -> None:
        super().__init__(name, f"rig 0.1's {name}, now {', '.join(parts)} (deprecated)")
        self.__parts = parts

    def __getattr__(self, attr: str):
        for part in self.__parts:
            mod = importlib.import_module(part)
            if hasattr(mod, attr):
                return getattr(mod, attr)
        raise AttributeError(f"module {self.__name__!r} has no attribute {attr!r}")


class _Loader(importlib.abc.Loader):
    def __init__(self, target: str | tuple[str, ...]) -> None:
        self.target = target
        self.spec = None

    def create_module(self, spec):
        if isinstance(self.target, str):
            _warn(spec.name, self.target)
            module = importlib.import_module(self.target)
            self.spec = module.__spec__  # importlib sets __spec__ to the old name's; exec_module puts it back
            return module
        _warn(spec.name, " / ".join(self.target))
        return _Parts(spec.name, self.target)

    def exec_module(self, module) -> None:
        if self.spec is not None:
            module.__spec__ = self.spec


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in RENAMED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Loader(RENAMED[fullname]))


def install() -> None:
    """Add the finder once, after every real one: a name that exists today is never shadowed."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())


def attributes(package: str, parts: tuple[str, ...]):
    """A module ``__getattr__`` for a package that was a module in rig 0.1: its old names, from ``parts``."""

    def __getattr__(attr: str):
        # `from package import submodule` asks the package for the attribute before importing the submodule
        if attr.startswith("__") or importlib.util.find_spec(f"{package}.{attr}") is not None:
            raise AttributeError(f"module {package!r} has no attribute {attr!r}")
        for part in parts:
            mod = importlib.import_module(part)
            if hasattr(mod, attr):
                warnings.warn(
                    f"{package}.{attr} is deprecated and goes in the next release: import it from {part}",
                    DeprecationWarning,
                    stacklevel=2,
                )
                return getattr(mod, attr)
        raise AttributeError(f"module {package!r} has no attribute {attr!r}")

    return __getattr__
