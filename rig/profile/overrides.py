"""``--set KEY.PATH=VALUE`` and overrides files: values parsed as YAML and validated like the file they change."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from rig.core.errors import ProfileError
from rig.core.yamlio import load_yaml_text, short_repr
from rig.profile.models import StrictModel
from rig.profile.specfile import load_spec


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=value`` into its path and a YAML-parsed value; raises ProfileError on bad syntax."""
    if "=" not in text:
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE")
    key, value = text.split("=", 1)
    path = key.strip().split(".")
    if not key.strip() or any(not p for p in path):
        raise ProfileError(f"--set {short_repr(text)}: expected KEY.PATH=VALUE with a non-empty dotted key")
    if len(key) > 200:
        raise ProfileError(f"--set {short_repr(key)}: a key path of {len(key)} characters is not a profile field")
    parsed = load_yaml_text(value, f"--set {key}") if value.strip() else None
    return path, parsed


def overrides_for_other_controllers(overrides: list[str] | tuple[str, ...], names: set[str]) -> list[str]:
    """The ``--set controller.params.X...`` overrides whose X is none of ``names`` (the run's controller): a single
    run would silently ignore them."""
    out = []
    for text in overrides:
        key = text.split("=", 1)[0].strip().split(".")
        if len(key) >= 3 and key[:2] == ["controller", "params"] and key[2] not in names:
            out.append(text)
    return out


def apply_overrides(data: Any, overrides: list[str]) -> Any:
    """Return a copy of ``data`` with each ``--set`` override applied (lists indexed by number)."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        set_path(data, path, value)
    return data


def set_path(data: Any, path: list[str], value: Any) -> None:
    """Set ``value`` at the dotted ``path`` inside ``data`` in place, as ``--set`` does (lists by index; missing
    mappings are created); raises ProfileError naming the path when it cannot be followed."""
    node = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        where = ".".join(path[: depth + 1])
        if isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if part not in node or node[part] is None:
                    if path[depth + 1].isdigit():
                        raise ProfileError(
                            f"--set {where}.{path[depth + 1]}: no such list item ({where} is not in the profile)"
                        )
                    node[part] = {}
                node = node[part]
        elif isinstance(node, list):
            if not part.isdigit():
                raise ProfileError(f"--set {where}: expected a list index, got {short_repr(part)}")
            idx = int(part)
            if idx >= len(node):
                raise ProfileError(f"--set {where}: index {idx} out of range (the list has {len(node)} items)")
            if last:
                node[idx] = value
            else:
                node = node[idx]
        else:
            raise ProfileError(f"--set {where}: cannot set a field inside a {type(node).__name__}")


class OverridesFile(StrictModel):
    """An overrides file (``--set-file``): the ``--set`` overrides of a suite's ``overrides:``, kept apart from
    the profiles (``rig tune`` writes its best gains as one)."""

    schema_version: Literal[1] = 1
    description: str = ""
    overrides: list[str] = Field(min_length=1)


def load_overrides_file(path: str | Path) -> tuple[str, ...]:
    """The overrides of an overrides file, each checked for KEY.PATH=VALUE syntax; raises :class:`ProfileError`
    with one line naming the file and the item."""
    path = Path(path)
    spec, _ = load_spec(path, OverridesFile, version_required=False)
    for i, text in enumerate(spec.overrides):
        try:
            parse_override(text)
        except ProfileError as e:
            raise ProfileError(f"{path}: overrides.{i}: {e}") from None
    return tuple(spec.overrides)
