"""Registries of controllers and backends: built in, installed plugins, or a ``package.module:Class`` path.

Three ways to name an implementation, tried in this order:

1. a built-in name (``arnnc``, ``sim``): a dict of ``name -> (module, class, description)`` imported only when asked
   for, as python-can does for its interfaces, so that a missing driver package fails only when its backend is used;
   an alias (``socketcan`` for ``can``) is another spelling of a built-in's name, listed but never shadowed;
2. an installed plugin: an entry point in the group ``rig.controllers`` or ``rig.backends`` of any installed
   distribution (``[project.entry-points."rig.controllers"] mylaw = "mypkg.law:MyLaw"``);
3. ``package.module:Class``: importable from the current environment (a quick try without packaging).

Every failure is one :class:`~rig.core.errors.InputError` line naming what was asked for and what is valid.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from rig.core.errors import InputError, UnknownNameError
from rig.core.suggest import did_you_mean

_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


@dataclass(frozen=True)
class Entry:
    """One registered implementation, for ``rig list``."""

    name: str
    origin: str  # "built-in", "plugin (distribution 1.2)", or "path"
    target: str  # "module:Class"
    description: str


class Registry:
    """Names -> classes for one kind of implementation (controller or backend)."""

    def __init__(
        self,
        kind: str,
        group: str,
        builtins: dict[str, tuple[str, str, str]],
        base: type,
        aliases: dict[str, str] | None = None,
    ) -> None:
        """``aliases``: other name -> the built-in's name it stands for. Raises ValueError for an alias of no
        built-in, or one that is itself a built-in's name."""
        self.kind = kind
        self.group = group
        self.builtins = dict(builtins)
        self.base = base
        self.aliases = dict(aliases or {})
        for alias, name in self.aliases.items():
            if name not in self.builtins or alias in self.builtins:
                raise ValueError(f"{kind} alias {alias!r} -> {name!r}: an alias names a built-in and is not one")

    def _plugins(self) -> dict[str, metadata.EntryPoint]:
        found: dict[str, metadata.EntryPoint] = {}
        for ep in metadata.entry_points(group=self.group):
            # built-ins and their aliases cannot be shadowed
            if ep.name not in self.builtins and ep.name not in self.aliases and ep.name not in found:
                found[ep.name] = ep
        return found

    def names(self) -> list[str]:
        """Built-in and plugin names, each implementation once (aliases and ``module:Class`` paths are not listed:
        they name the same classes)."""
        return sorted(set(self.builtins) | set(self._plugins()))

    def canonical(self, name: str) -> str:
        """The name ``name`` stands for: an alias's built-in, any other name as given."""
        return self.aliases.get(name, name)

    def _unknown(self, name: str) -> UnknownNameError:
        return UnknownNameError(
            f"unknown {self.kind} {name!r}; valid {self.kind}s: {', '.join(self.names())} "
            f"(or an installed plugin, or package.module:Class){did_you_mean(name, self.names())}"
        )

    def get(self, name: str) -> type:
        """The class registered as ``name`` (or the built-in an alias stands for).

        Raises:
            UnknownNameError: no such name (the message lists the valid ones).
            InputError: a plugin or path that cannot be imported or is not a subclass of the contract.
            ImportError: a built-in whose module cannot be imported (the caller says why it is unavailable).
        """
        if not isinstance(name, str) or not name:
            raise self._unknown(str(name))
        name = self.canonical(name)
        if name in self.builtins:
            module, cls, _ = self.builtins[name]
            return self._check(name, getattr(importlib.import_module(module), cls))
        plugins = self._plugins()
        if name in plugins:
            ep = plugins[name]
            try:
                obj = ep.load()
            except Exception as e:  # noqa: BLE001 - a broken plugin is the user's input, reported in one line
                raise InputError(
                    f"{self.kind} plugin {name!r} ({ep.value}): cannot load it: {type(e).__name__}: {e}"
                ) from None
            return self._check(name, obj)
        if _PATH.match(name):
            module, _, cls = name.partition(":")
            try:
                mod = importlib.import_module(module)
            except Exception as e:  # noqa: BLE001
                raise InputError(f"{self.kind} {name!r}: cannot import {module}: {type(e).__name__}: {e}") from None
            if not hasattr(mod, cls):
                raise InputError(f"{self.kind} {name!r}: module {module} has no {cls}")
            return self._check(name, getattr(mod, cls))
        raise self._unknown(name)

    def _check(self, name: str, obj: Any) -> type:
        if not (isinstance(obj, type) and issubclass(obj, self.base)):
            raise InputError(
                f"{self.kind} {name!r}: {obj!r} is not a subclass of {self.base.__module__}.{self.base.__qualname__}"
            )
        return obj

    def entries(self) -> list[Entry]:
        """Every built-in, alias and installed plugin, with where it comes from (loading nothing)."""
        out = [Entry(n, "built-in", f"{m}:{c}", d) for n, (m, c, d) in self.builtins.items()]
        for alias, name in self.aliases.items():
            module, cls, _ = self.builtins[name]
            out.append(Entry(alias, "built-in", f"{module}:{cls}", f"alias of {name}"))
        for n, ep in self._plugins().items():
            dist = getattr(ep, "dist", None)
            origin = f"plugin ({dist.name} {dist.version})" if dist is not None else "plugin"
            out.append(Entry(n, origin, ep.value, self._describe(ep)))
        return sorted(out, key=lambda e: e.name)

    @staticmethod
    def _describe(ep: metadata.EntryPoint) -> str:
        try:
            obj = ep.load()
        except Exception as e:  # noqa: BLE001 - listed as broken, never fatal
            return f"(cannot load: {type(e).__name__}: {e})"
        doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()
        return str(getattr(obj, "description", "") or (doc[0] if doc else ""))
