"""``rig validate`` (check files without running them) and ``rig list`` (what there is, and where it comes from)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.controllers import REGISTRY as CONTROLLERS
from rig.drivers import REGISTRY as BACKENDS
from rig.errors import InputError
from rig.profile import load_profile
from rig.suite import load_suite
from rig.yamlio import load_yaml_file

REPO = Path(__file__).resolve().parent.parent.parent


def register(sub) -> None:
    p = sub.add_parser(
        "validate",
        help="check profiles and suite files without running them",
        description="Validate profile and suite files; prints one line per file. Exit 2 if any file is invalid.",
    )
    p.add_argument("files", metavar="FILE", nargs="+", help="profile or suite YAML files")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="validate with these overrides applied",
    )
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser(
        "list",
        help="list profiles, controllers and backends",
        description="List the shipped profiles and suites, and every controller and backend: "
        "built in, or installed as a plugin (entry-point groups rig.controllers, rig.backends).",
    )
    p.add_argument(
        "--profiles-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where to look for profiles (default: ./profiles, else the repository's)",
    )
    p.set_defaults(handler=cmd_list)


def cmd_validate(a: argparse.Namespace) -> int:
    bad = 0
    for f in a.files:
        try:
            data = load_yaml_file(Path(f))
            if isinstance(data, dict) and "profiles" in data:
                s = load_suite(f, tuple(a.overrides))
                print(
                    f"ok  {f}: suite {s.spec.name}, {len(s.profiles)} profiles, "
                    f"controllers {', '.join(s.spec.controllers)}"
                )
            else:
                p = load_profile(f, a.overrides)
                print(f"ok  {f}: profile {p.name}, {p.spec.reference.kind}, {p.spec.duration_s:g} s")
        except InputError as e:
            bad += 1
            print(f"rig: error: {e}", file=sys.stderr)
    return 2 if bad else 0


def _profiles_root(arg: Path | None) -> Path:
    if arg is not None:
        return arg
    here = Path("profiles")
    return here if here.is_dir() else REPO / "profiles"


def cmd_list(a: argparse.Namespace) -> int:
    root = _profiles_root(a.profiles_dir)
    print(f"profiles ({root}):")
    files = sorted(root.rglob("*.yaml")) if root.is_dir() else []
    for f in files:
        try:
            d = load_yaml_file(f)
            kind = "suite  " if isinstance(d, dict) and "profiles" in d else "profile"
            desc = (d or {}).get("description", "") if isinstance(d, dict) else ""
        except InputError:
            kind, desc = "invalid", "(does not parse; run rig validate)"
        print(f"  {kind} {f}  {desc}")
    if not files:
        print("  (none)")
    for title, reg in (("controllers", CONTROLLERS), ("backends", BACKENDS)):
        print(f"{title}:")
        for e in reg.entries():
            print(f"  {e.name:10s} {e.description}  [{e.origin}: {e.target}]")
    return 0
