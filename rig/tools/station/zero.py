"""``rig daq zero``: the sensors' offsets at rest with the valve centred, written into the station file.

The valve is held at its centre with the enable bit clear (nothing can move by command) while the rig waits for the
position and both pressures to settle (the station's ``start:`` tolerances); then the means over the hold window
against what the sensors should read — ``--position-m`` (where the piston is, e.g. against a gauge block) and/or
``--pressure-pa`` (what both chambers hold, e.g. atmospheric with the supply off) — give the offsets. A piston
that moves, or pressures that do not settle within the timeout, refuse the zero (an error of the bench).

The offsets go into the station file as one ``zero:`` line, everything else in the file kept as it was — the
user's comments and layout included: only the rig's own ``zero:`` block (and the comment line it writes above it)
is replaced, and the file is read back and checked to hold exactly the same data but the zero before it replaces
the old one (no YAML round trip, which would lose the comments; ruamel is not a dependency). Later runs on the
station subtract them (the CAN backend's ``sensor_offsets``) and record them (``backend.sensor_offsets``,
``bench.station.zero``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from rig.core.errors import InputError, ProfileError
from rig.core.formats import set_text
from rig.core.writable import cannot_write
from rig.core.yamlio import load_yaml_text
from rig.profile.catalog import shipped_name
from rig.profile.models import SafetySection
from rig.profile.stations import StartSpec, ZeroSpec
from rig.record import files as records
from rig.run.rest import Pace, Ticks, interlocks_of, settle
from rig.tools.station.session import PERIOD_S, Bench, opened

#: the comment the rig writes above its zero: line (a line starting so is the rig's, replaced with it)
COMMENT = "# rig daq zero"
_ZERO_KEY = re.compile(r"^zero\s*:")


def measure(bench: Bench, hold_s: float, timeout_s: float) -> dict[str, Any]:
    """The means of the raw readings (m, Pa) once settled with the valve centred and disabled; raises BenchError
    (not at rest within ``timeout_s``), BackendError (no DAQ)."""
    base = bench.station.start if bench.station is not None else StartSpec()
    spec = StartSpec(kind="settle", hold_s=hold_s, timeout_s=max(timeout_s, hold_s),
                     position_tol_m=base.position_tol_m, pressure_tol_pa=base.pressure_tol_pa)  # fmt: skip
    n = int(round(spec.timeout_s / PERIOD_S)) + 16
    with opened(bench, n) as b:
        ticks = Ticks(b, interlocks_of(SafetySection()), Pace(PERIOD_S, bench.plan.real_plant), hold=b.hold_disabled)
        figures = settle(ticks, spec, None, bench.what)
    return figures


def offsets(
    figures: dict[str, Any], position_m: float | None, pressure_pa: float | None, old: ZeroSpec | None, when: str
) -> ZeroSpec:
    """The zero from the settled means and the true values; a quantity not given keeps the station's old offset.
    Raises InputError for an offset beyond its bounds (a sensor that needs calibrating, not zeroing)."""
    old = old or ZeroSpec()
    values = {
        "position_m": figures["position_m"] - position_m if position_m is not None else old.position_m,
        "pa_pa": figures["pa_pa"] - pressure_pa if pressure_pa is not None else old.pa_pa,
        "pb_pa": figures["pb_pa"] - pressure_pa if pressure_pa is not None else old.pb_pa,
    }
    said = []
    if position_m is not None:
        said.append(f"x read {figures['position_m'] * 1e3:.4f} mm for {position_m * 1e3:g} mm")
    if pressure_pa is not None:
        pa_kpa, pb_kpa = figures["pa_pa"] / 1e3, figures["pb_pa"] / 1e3
        said.append(f"pa read {pa_kpa:.3f} kPa, pb {pb_kpa:.3f} kPa for {pressure_pa / 1e3:g} kPa")
    for key, limit, unit, scale in (("position_m", 0.05, "mm", 1e3), ("pa_pa", 1e5, "kPa", 1e-3),
                                    ("pb_pa", 1e5, "kPa", 1e-3)):  # fmt: skip
        if abs(values[key]) > limit:
            raise InputError(
                f"rig daq zero: the {key.split('_')[0]} offset would be {values[key] * scale:+.3f} {unit}, beyond "
                f"±{limit * scale:g} {unit}: a sensor this far off needs calibrating, not zeroing (is the true value "
                f"you gave what it holds now? {'; '.join(said)})"
            )
    return ZeroSpec(**{k: float(v) for k, v in values.items()}, measured_utc=when,
                    note="at rest, valve centred: " + "; ".join(said))  # fmt: skip


def zero_line(zero: ZeroSpec) -> str:
    """The ``zero:`` line (flow style, numbers that read back exactly) and the rig's comment above it."""
    data = zero.model_dump()
    return (
        f"{COMMENT} ({zero.measured_utc}): sensor offsets at rest, valve centred; later runs subtract them\n"
        f"zero: {set_text(data)}\n"
    )


def replace_zero(text: str, zero: ZeroSpec) -> str:
    """``text`` (a station file) with its top-level ``zero:`` block — and the rig's comment line right above it —
    replaced by :func:`zero_line`, or that line appended; every other line as it was."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if _ZERO_KEY.match(ln)), None)
    if start is None:
        body = text if (not text or text.endswith("\n")) else text + "\n"
        return body + zero_line(zero)
    end = start + 1
    last_indented = start
    while end < len(lines):  # the block: indented lines (blank ones between them) after the key
        ln = lines[end]
        if ln.strip() == "" or ln.lstrip().startswith("#"):
            end += 1
            continue
        if ln[0] in " \t":
            last_indented = end
            end += 1
            continue
        break
    end = last_indented + 1
    if start > 0 and lines[start - 1].startswith(COMMENT):
        start -= 1
    return "".join(lines[:start]) + zero_line(zero) + "".join(lines[end:])


def writable_station(path: Path | str) -> Path:
    """The file a zero of the station at ``path`` is written to: ``path`` itself, or the file it links to (the
    link is kept). Call it before measuring: raises InputError for a shipped station (copy it first) or a file
    the rig cannot replace — the file, or a new one in its directory for the atomic rename (tried, so a read-only
    file system refuses root too)."""
    path = Path(path)
    if shipped_name(path) is not None:
        raise InputError(
            f"{path}: a station shipped with the rig; copy it to a file of your own (cp {path} bench.yaml) and "
            "zero that"
        )
    target = path.resolve()
    why = cannot_write(target, replace=True)
    if why is not None:
        named = f"{path}" if target == path.absolute() else f"{path} → {target}"
        raise InputError(f"--station {named}: cannot write it ({why})")
    return target


def write_zero(path: Path | str, zero: ZeroSpec) -> None:
    """Write ``zero`` into the station file at ``path`` (:func:`replace_zero`), atomically, after checking that the
    new text holds the same data but the zero; through a symbolic link, into the file it names (the link kept).
    Raises InputError as :func:`writable_station` does, or for a file whose text the rig cannot edit safely."""
    path = writable_station(path)
    text = path.read_text(encoding="utf-8")
    new = replace_zero(text, zero)
    before = load_yaml_text(text, str(path))
    try:
        after = load_yaml_text(new, str(path))
    except ProfileError:  # the edit broke the file (an anchor on the old zero, say): the rig's text, not the user's
        after = None
    expected = {k: v for k, v in before.items() if k != "zero"} | {"zero": zero.model_dump()}
    got = dict(after) if isinstance(after, dict) else None
    if got != expected:
        raise InputError(
            f"{path}: its zero: section is written in a way the rig cannot replace line by line; remove it and run "
            "rig daq zero again"
        )
    records.write_text(path, new)


def now_utc() -> str:
    return records.utc_now()
