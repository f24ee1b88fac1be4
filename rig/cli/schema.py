"""``rig schema profile|record``: the JSON Schema of a profile file or of a run's ``record.json``, generated from the
models that validate them (pydantic), for editors and other tools. The copies under ``docs/schemas/`` are these,
kept equal by a test."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rig.cli.parser import COMMAND_HELP
from rig.core.errors import InputError

#: what each schema describes: the model, its title, and the file under docs/schemas/
SCHEMAS = {
    "profile": ("rig.profile.models", "ProfileSpec", "a rig test profile (YAML)", "profile.schema.json"),
    "record": ("rig.record.schema", "RunRecord", "a rig run's record.json", "record.schema.json"),
}


def json_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``kind`` (:data:`SCHEMAS`); raises KeyError for another kind."""
    import importlib

    module, model, title, _ = SCHEMAS[kind]
    schema = getattr(importlib.import_module(module), model).model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema, "title": title}


def schema_text(kind: str) -> str:
    return json.dumps(json_schema(kind), indent=2, ensure_ascii=False) + "\n"


def register(sub) -> None:
    p = sub.add_parser(
        "schema",
        help=COMMAND_HELP["schema"],
        description="Print the JSON Schema of a profile file or of a run's record.json, generated from the models "
        "that validate them. An editor validates a profile against it (VS Code's YAML extension: a "
        "'# yaml-language-server: $schema=profile.schema.json' first line, or yaml.schemas in its settings); the "
        "rig's own validation (rig validate) says more: it also checks values against each other and the plant "
        "and controller parameters by name. docs/schemas/ holds both.",
        epilog="exit status: 0 printed or written, 2 bad input",
    )
    p.add_argument("kind", choices=tuple(SCHEMAS), help="profile or record")
    p.add_argument("--out", metavar="FILE", type=Path, help="write it to FILE instead of printing it")
    p.set_defaults(handler=cmd_schema)


def cmd_schema(a: argparse.Namespace) -> int:
    text = schema_text(a.kind)
    if a.out is None:
        print(text, end="")
        return 0
    if not a.out.parent.is_dir():
        raise InputError(f"--out {a.out}: no such directory {a.out.parent}")
    try:
        a.out.write_text(text)
    except OSError as e:
        raise InputError(f"--out {a.out}: cannot write it ({e.strerror or e})") from None
    print(a.out)
    return 0
