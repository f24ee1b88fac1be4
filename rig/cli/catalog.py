"""``rig validate`` (check files without running them) and ``rig list`` (what there is, and where it comes from)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.cli.common import add_set_args
from rig.cli.parser import COMMAND_HELP
from rig.controllers import REGISTRY as CONTROLLERS
from rig.core.errors import InputError
from rig.core.yamlio import load_yaml_file
from rig.drivers import REGISTRY as BACKENDS
from rig.drivers import plant_judge
from rig.profile.catalog import shipped_files, shipped_name, shipped_root, short_names, spec_path
from rig.profile.stations import DEFAULT_BACKEND, check_station, is_station, station_of
from rig.run.station import resolve_station, station_options


def register(sub) -> None:
    p = sub.add_parser(
        "validate",
        help=COMMAND_HELP["validate"],
        description="Validate profile, suite, study, campaign, tune and station files (profiles/stations/: a "
        "backend: section only, checked by the backend it names without opening anything); prints one line per "
        "file. Exit 2 if any file is invalid.",
    )
    p.add_argument(
        "files",
        metavar="FILE",
        nargs="+",
        type=spec_path,
        help="profile, suite, study, campaign, tune or station files (or shipped names)",
    )
    add_set_args(p)
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser(
        "list",
        help=COMMAND_HELP["list"],
        description="List the shipped profiles and suites, and every controller and backend: "
        "built in, or installed as a plugin (entry-point groups rig.controllers, rig.backends).",
    )
    p.add_argument(
        "--profiles-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="list the YAML files under DIR instead of the shipped ones",
    )
    p.add_argument(
        "--device-files",
        "--dbc",
        action="store_true",
        help="list only the device files the rig ships (its DAQ's DBC, the demo box's DBC, the CANopen emulator's "
        "EDS) with their paths, one per line: for cantools decode, candump filters or a CANopen tool",
    )
    p.set_defaults(handler=cmd_list)


def file_kind(data: object) -> str:
    """What a YAML file is, by its keys: study (readings:), tune (space:), campaign (sweep:, seeds:, keep:), suite
    (profiles:), overrides (only overrides:), station (a backend: section and no more), else profile."""
    if not isinstance(data, dict):
        return "profile"
    if "readings" in data:
        return "study"
    if "space" in data:
        return "tune"
    if "profiles" in data and any(k in data for k in ("sweep", "seeds", "keep")):
        return "campaign"
    if "profiles" in data:
        return "suite"
    if "overrides" in data and "reference" not in data:
        return "overrides"
    if is_station(data):
        return "station"
    return "profile"


def cmd_validate(a: argparse.Namespace) -> int:
    # here, not at the top: rig list needs none of them (they bring numba, Dask and scipy)
    from rig.batch.campaign.sweep import load_campaign
    from rig.batch.study.runner import plan
    from rig.batch.study.spec import load_study
    from rig.batch.suite import load_suite
    from rig.batch.tune.spec import load_tune
    from rig.profile.load import load_profile
    from rig.profile.overrides import load_overrides_file

    bad = 0
    for f in a.files:
        try:
            data = load_yaml_file(Path(f))
            kind = file_kind(data)
            if kind == "study":
                st = load_study(f)
                print(f"ok  {f}: study {st.spec.name}, {len(st.spec.readings)} readings, {len(plan(st))} runs")
            elif kind == "campaign":
                c = load_campaign(f, tuple(a.overrides))
                print(f"ok  {f}: campaign {c.spec.name}, {c.n_points} points, {len(c.tasks)} runs")
            elif kind == "tune":
                t = load_tune(f, tuple(a.overrides))
                dims = ", ".join(f"{k} {len(v)}" for k, v in t.spaces.items())
                print(f"ok  {f}: tune {t.spec.name}, {len(t.bases)} profiles, parameters: {dims}")
            elif kind == "overrides":
                print(f"ok  {f}: overrides, {len(load_overrides_file(f))} items")
            elif kind == "station":
                name, opts = check_station(Path(f))
                where = f"{opts.get('interface', '?')}/{opts.get('channel', '?')}"
                print(
                    f"ok  {f}: station, backend {name} on {where}"
                    + (", emulator" if opts.get("emulator") else "")
                    + f"; {station_summary(Path(f))}"
                )
            elif kind == "suite":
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
            print(f"rig: error: {short_names(str(e))}", file=sys.stderr)
    return 2 if bad else 0


def station_summary(path: Path, validate: bool = True) -> str:
    """What a station's bench is, in a few words: real or simulated plant, real time, the declared start, a zero.
    Raises InputError for a station that does not validate (``validate``: its backend options checked first, as
    ``rig validate`` does; ``rig list`` describes the shipped ones without opening their EDS or python-can)."""
    st = station_of(path)
    name = str(st.backend.get("name") or DEFAULT_BACKEND)
    if validate:
        check_station(path)
    opts = {**station_options(st)}
    bench = resolve_station(name, plant_judge(name, opts), opts, st, realtime=True)
    parts = ["real plant" if bench.real_plant else "simulated plant"]
    if st.simulated_plant is not None:
        parts[0] += " (declared)"
    parts.append("real time required" if bench.realtime_required else "lockstep or real time")
    if bench.start is not None:
        parts.append(f"start: {bench.start.kind}")
    if st.zero is not None:
        parts.append(f"zeroed {st.zero.measured_utc or ''}".rstrip())
    return ", ".join(parts)


def _describe(f: Path) -> tuple[str, str]:
    try:
        d = load_yaml_file(f)
    except InputError:
        return "invalid", "(does not parse; run rig validate)"
    desc = d.get("description", "") if isinstance(d, dict) else ""
    kind = file_kind(d)
    desc = " ".join(str(desc).split())
    if kind == "station":
        try:
            said = station_summary(f, validate=False)
            desc = f"{desc} [{said}]" if desc else f"[{said}]"
        except InputError:
            desc += " (invalid; run rig validate)"
    return kind, desc


def device_files() -> list[tuple[str, Path]]:
    """The DBC and EDS files of the shipped devices: (kind, path)."""
    from importlib.resources import files

    out = []
    for package, pattern, kind in (("rig.drivers.can", "*.dbc", "dbc"), ("rig.drivers.canopen", "*.eds", "eds")):
        out += [(kind, p) for p in sorted(Path(str(files(package))).glob(pattern))]
    return out


def cmd_list(a: argparse.Namespace) -> int:
    if a.device_files:
        for kind, path in device_files():
            print(f"{kind}  {path.name:16s} {path}")
        return 0
    if a.profiles_dir is not None:
        root = a.profiles_dir
        if not root.is_dir():  # a typo would list "(none)", as an empty directory does
            raise InputError(f"--profiles-dir {root}: {'not a directory' if root.exists() else 'no such directory'}")
        print(f"profiles ({root}):")
        entries = [(str(f), f) for f in sorted(root.rglob("*.yaml"))]
    else:
        print(f"shipped profiles (run by name, e.g. rig run paper/sine_025hz; files in {shipped_root()}):")
        entries = [(shipped_name(f) or str(f), f) for f in shipped_files()]
    width = max((len(n) for n, _ in entries), default=0)
    for name, f in entries:
        kind, desc = _describe(f)
        print(f"  {kind:8s} {name:{width}s}  {desc}")
    if not entries:
        print("  (none)")
    for title, reg in (("controllers", CONTROLLERS), ("backends", BACKENDS)):
        print(f"{title}:")
        for e in reg.entries():
            print(f"  {e.name:10s} {e.description}  [{e.origin}: {e.target}]")
    return 0
