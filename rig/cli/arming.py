"""Arming: the one question every command that can move a real cylinder asks before anything opens.

``rig run``, ``suite``, ``campaign``, ``tune``, ``check backend --allow-motion`` and ``jog`` on a real plant
(:mod:`rig.run.station`) show what they will do — the station, interface, channel and bitrate, the profiles and
controllers, the interlock limits — and then, on a terminal, ask; ``--yes`` answers for them where there is no
terminal (a script, CI). Without a terminal and without ``--yes`` the command is refused: exit 2, one line naming
``--yes``, nothing opened. An answer other than yes stops it the way Ctrl-C before the start would (nothing moved).
On a simulated plant nothing is asked.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, TextIO

from rig.batch.jobs import announce_stderr
from rig.core.errors import Aborted, InputError
from rig.run.plan import RunRequest, plan_station
from rig.run.station import StationPlan


@dataclass
class Motion:
    """What a command is about to do on its bench, as the arming question shows it."""

    command: str  # "rig run", "rig suite paper", ...
    bench: StationPlan
    profiles: list[str] = field(default_factory=list)
    controllers: list[str] = field(default_factory=list)
    safety: list[Any] = field(default_factory=list)  # the profiles' safety: sections (the interlocks)
    doing: str = ""  # what moves, in words, when there is no profile (a jog, a check)


def interlock_text(safety: Any) -> str:
    """A profile's interlocks in one line (units in the text)."""
    return (
        f"position within ±{safety.x_limit_m * 1e3:.1f} mm, pa and pb within {safety.p_min_pa / 1e3:.0f}–"
        f"{safety.p_max_pa / 1e3:.0f} kPa, at most {safety.max_missed_ticks} missed ticks, no tick later than "
        f"{safety.max_late_s * 1e3:g} ms"
    )


def _listed(names: Iterable[str], most: int = 8) -> str:
    names = list(dict.fromkeys(names))
    if len(names) <= most:
        return ", ".join(names)
    return ", ".join(names[:most]) + f", … ({len(names)} in all)"


def describe(m: Motion) -> list[str]:
    """The lines the arming question shows."""
    st = m.bench.station
    o = m.bench.options
    lines = [
        f"{m.command} will drive a real cylinder: {m.bench.why}",
        f"  station    {st.name} ({st.path})" if st is not None else "  station    none (the command line's options)",
        f"  bus        interface {o.get('interface', '?')}, channel {o.get('channel', '?')}, bitrate "
        f"{o.get('bitrate') or 1_000_000} bit/s",
    ]
    if m.profiles:
        lines.append(f"  profiles   {_listed(m.profiles)}")
    if m.controllers:
        lines.append(f"  controller {_listed(m.controllers)}")
    if m.doing:
        lines.append(f"  doing      {m.doing}")
    texts = list(dict.fromkeys(interlock_text(s) for s in m.safety))
    for i, text in enumerate(texts):
        head = "interlocks" if i == 0 else ""
        lines.append(f"  {head:10s} {text}" + (f" ({len(texts)} sets among the profiles)" if i == 0 and len(texts) > 1
                                                 else ""))  # fmt: skip
    if m.bench.start is not None:
        lines.append(f"  start      {m.bench.start.kind} before each run (the station's start:)")
    return lines


def arm(m: Motion, yes: bool, stdin: TextIO | None = None, stderr: TextIO | None = None) -> None:
    """Ask (on a terminal) or accept ``--yes``, when the plant is real; nothing happens on a simulated one.

    Raises InputError (exit 2) without a terminal and without ``yes``; Aborted when the answer is not yes.
    """
    if not m.bench.real_plant:
        return
    stdin = sys.stdin if stdin is None else stdin
    stderr = sys.stderr if stderr is None else stderr
    lines = describe(m)
    if yes:
        print("rig: " + "\nrig: ".join(lines) + "\nrig: armed by --yes", file=stderr, flush=True)
        return
    if not _is_terminal(stdin):
        raise InputError(
            f"{m.command}: {m.bench.where} drives a real cylinder and there is no terminal to ask on: give --yes to "
            "arm it (nothing was opened)"
        )
    print("\n".join(lines), file=stderr, flush=True)
    print("Arm and move it? Type yes to go on: ", end="", file=stderr, flush=True)
    answer = stdin.readline()
    if answer.strip().lower() not in ("y", "yes"):
        raise Aborted(f"{m.command}: not armed (answered {answer.strip()[:20]!r}); nothing moved")


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def bench_of_batch(command: str, requests: list[RunRequest], controllers: list[str], yes: bool) -> StationPlan:
    """The bench of every run a batch will make (one per profile: a real plant without --realtime is refused
    here, before anything opens), armed once for all of them; returns the first profile's."""
    benches = [plan_station(r) for r in requests]
    bench = benches[0]
    arm(
        Motion(command, bench, [r.profile.name for r in requests], controllers,
               [r.profile.spec.safety for r in requests]),
        yes,
    )  # fmt: skip
    return bench


def serialised_jobs(bench: StationPlan, asked: int | None, option: str) -> int:
    """1 on a bench with one plant outside the run (said in one line when more were asked for), else ``asked``."""
    if bench.serialised and asked is not None and asked > 1:
        announce_stderr(
            f"{bench.where}: one plant, one run at a time: {option} {asked} ignored, the runs go one after another "
            "in this process"
        )
        return 1
    return asked if asked is not None else 1
