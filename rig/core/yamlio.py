"""Strict YAML reading for every spec file (profiles, suites, campaigns, studies, tune, station and overrides files):
duplicate keys are an error, not a silent overwrite; and where a path written inside such a file points."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from rig.core.errors import ProfileError
from rig.core.suggest import did_you_mean_file


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters: an error line names the value, it does not echo a megabyte."""
    r = repr(value)
    return r if len(r) <= limit else f"{r[: limit - 12]}… ({len(r)} chars)"


MAX_YAML_BYTES = 1 << 20  # a profile, a suite or a station file is a few kB; anything this large is a mistake

_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"


#: libyaml's parser where PyYAML was built with it (its wheels are): a tenth of the pure-Python parser's time, which is
#: most of what ``rig list`` does; it also bounds the nesting depth itself
_SafeLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _StrictLoader(_SafeLoader):
    """SafeLoader without YAML 1.1's surprising numbers: ``1:20`` (sexagesimal 80), ``0x28`` (40), ``010`` (octal 8)
    and ``1_000`` stay strings, which validation then rejects by name; ``1e-4`` is a number (YAML 1.1 reads it as a
    string)."""

    yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT_TAG, _FLOAT_TAG)]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }


_StrictLoader.add_implicit_resolver(_INT_TAG, re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$"), list("-+0123456789"))
_StrictLoader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(
        r"""^(?:[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9]+[eE][-+]?[0-9]+
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _node_text(node: yaml.Node, limit: int = 60) -> str:
    """A node as it was written, roughly (``[1, 2]``, ``{a: 1}``): a key that is not constructed yet has no value to
    show (PyYAML fills a collection after the mapping that holds it)."""
    if isinstance(node, yaml.ScalarNode):
        text = str(node.value)
    elif isinstance(node, yaml.SequenceNode):
        text = "[" + ", ".join(_node_text(n, limit) for n in node.value) + "]"
    elif isinstance(node, yaml.MappingNode):
        text = "{" + ", ".join(f"{_node_text(k, limit)}: {_node_text(v, limit)}" for k, v in node.value) + "}"
    else:
        text = "?"
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _mapping_no_duplicates(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[object, int] = {}  # key -> its line (0-based)
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {_node_text(key_node)}", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {short_repr(key)} (first at line {seen[key] + 1})", key_node.start_mark
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_no_duplicates)


def load_yaml_text(text: str, source: str) -> Any:
    """Parse YAML text; raises :class:`ProfileError` naming ``source`` and the line on any syntax problem."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ProfileError(f"{source}: {where}malformed YAML: {problem}") from None
    except RecursionError:
        raise ProfileError(f"{source}: malformed YAML: nested too deeply") from None


def load_yaml_file(path: Path) -> Any:
    """Read and parse a YAML file; raises :class:`ProfileError` if it cannot be read or parsed."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ProfileError(f"{path}: is a directory, expected a YAML file")
        if not path.exists():
            raise ProfileError(f"{path}: no such file{did_you_mean_file(path)}")
        if not path.is_file():
            raise ProfileError(f"{path}: not a regular file, expected a YAML file")
        with open(path, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise ProfileError(f"{path}: cannot read: {e.strerror or e}") from None
    if len(data) > MAX_YAML_BYTES:
        raise ProfileError(f"{path}: larger than {MAX_YAML_BYTES >> 20} MB, not a profile, suite or station file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProfileError(f"{path}: not UTF-8 text (byte {e.start})") from None
    return load_yaml_text(text, str(path))


def path_in_file(base_dir: Path | None, written: str) -> Path:
    """Where a path written inside a spec file points: ``~`` expanded, then an absolute path as it is and a relative
    one against ``base_dir`` (the file's own directory; None: the working directory). Never raises."""
    p = Path(written).expanduser()
    return p if p.is_absolute() else Path(base_dir or ".") / p
