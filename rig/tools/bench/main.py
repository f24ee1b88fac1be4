"""``rig bench`` without a section flag: the loop figures, and the CAN, Rerun, readout, soak or real-time sections asked
for."""

from __future__ import annotations

import json
from typing import Any

from rig.tools.bench.can import can_realtime, format_can
from rig.tools.bench.loop import bench, format_report
from rig.tools.bench.readout import format_readout, readout_overhead
from rig.tools.bench.realtime import format_realtime, realtime_bench
from rig.tools.bench.rerun import format_rerun, rerun_overhead
from rig.tools.bench.soak import format_soak, soak


def main(
    as_json: bool,
    repeats: int,
    peer_s: float,
    can_s: float | None = None,
    rerun_s: float | None = None,
    soak_s: float | None = None,
    readout_s: float | None = None,
    realtime_s: float | None = None,
) -> int:
    if soak_s:  # a long real-time run on its own: the other sections would only disturb it
        r: dict[str, Any] = {"soak": soak(soak_s)}
        print(json.dumps(r, indent=2) if as_json else format_soak(r["soak"]))
        return 0
    if realtime_s:  # the tail against the machine's floor, on its own: the lockstep figures would only disturb it
        r = {"realtime": realtime_bench(realtime_s, repeats=repeats)}
        print(json.dumps(r, indent=2) if as_json else format_realtime(r["realtime"]))
        return 0
    r = bench(repeats=repeats, peer_s=peer_s, quiet=False)
    if can_s:
        r["can_realtime"] = can_realtime(can_s)
    if rerun_s:
        r["rerun"] = rerun_overhead(rerun_s)
    if readout_s:
        r["readout"] = readout_overhead(readout_s, repeats=repeats)
    if as_json:
        print(json.dumps(r, indent=2))
    else:
        print(format_report(r))
        if can_s:
            print(format_can(r["can_realtime"]))
        if rerun_s:
            print(format_rerun(r["rerun"]))
        if readout_s:
            print(format_readout(r["readout"]))
    return 0
