"""``rig daq ping``: is the DAQ there and answering — its heartbeat, a SENSOR sample with its status bits, the
counters, the bus state and the SYNC → SENSOR round trip — without ever enabling the valve.

The valve command sent with each SYNC is the centre (5.0 V) with the enable bit clear: it keeps the DAQ's command
watchdog quiet, and the DAQ holds its own safe centre whatever the value.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from rig.run.rest import Pace
from rig.tools.station.session import PERIOD_S, Bench, opened

#: the DAQ heartbeat's states, as the DBC names them
HB_STATES = {0: "idle", 1: "running", 2: "watchdog_tripped"}


def ping(bench: Bench, count: int = 20) -> dict[str, Any]:
    """``count`` SYNCs answered by SENSOR frames, the valve held centred and disabled; returns the figures (µs, mm,
    kPa). Raises BackendError when the DAQ does not answer (no heartbeat, no SENSOR), SafetyTrip never (nothing is
    armed)."""
    pace = Pace(PERIOD_S, realtime=bench.plan.real_plant)
    rtt_us: list[float] = []
    with opened(bench, count + 8) as b:
        heartbeat = dict(b.daq_status)
        sample: dict[str, Any] = {}
        meas = np.zeros(3)
        for k in range(count):
            pace.wait(k)
            t0 = time.perf_counter()
            meas = np.array(b.read(k))
            rtt_us.append((time.perf_counter() - t0) * 1e6)
            b.hold_disabled()
            sample = dict(b.last_sensor)
        counts = dict(b.counts)
        node = b.ping_details()
        bus = bus_state(b.cfg)
        status_after = dict(b.daq_status)
        offsets = dict(zip(("position_m", "pa_pa", "pb_pa"), b.offsets, strict=True))
    rtt = np.array(rtt_us)
    return {
        "where": bench.plan.where,
        "station": bench.plan.station_name,
        "heartbeat": heartbeat,
        "heartbeat_state": HB_STATES.get(int(heartbeat.get("state", -1)), "?"),
        "daq_status_after": status_after,
        "sensor": {
            "position_mm": float(meas[0] * 1e3),
            "pa_kpa": float(meas[1] / 1e3),
            "pb_kpa": float(meas[2] / 1e3),
            "counter": sample.get("counter"),
            "status_watchdog": sample.get("status_watchdog"),
            "status_sensor_fault": sample.get("status_sensor_fault"),
            "status_valve_enabled": sample.get("status_valve_enabled"),
        },
        "sensor_offsets_applied": offsets,
        "syncs": count,
        "round_trip_us": {
            "min": float(rtt.min()),
            "median": float(np.median(rtt)),
            "max": float(rtt.max()),
        },
        "counts": counts,
        "bus": bus,
        "valve": "never enabled: every VALVE_CMD centred (5.0 V) with enable 0"
        if node is None
        else f"held at the safe command: every {node['command_frame']} centred (5.0 V)",
        "node": node,
    }


def bus_state(cfg: dict[str, Any]) -> dict[str, Any]:
    """What the operating system says of a SocketCAN interface (``operstate``; a CAN controller's state, e.g.
    ERROR-ACTIVE, and its error counters from ``ip -details -json``); python-can's own word for other interfaces."""
    iface, channel = str(cfg.get("interface")), str(cfg.get("channel"))
    out: dict[str, Any] = {"interface": iface, "channel": channel}
    if iface != "socketcan":
        out["state"] = "not reported by this interface"
        return out
    sysfs = Path("/sys/class/net") / channel
    try:
        out["operstate"] = (sysfs / "operstate").read_text().strip()
        out["up"] = bool(int((sysfs / "flags").read_text().strip(), 16) & 0x1)
    except (OSError, ValueError):
        out["operstate"] = "unknown (no /sys entry)"
    try:
        text = subprocess.run(
            ["ip", "-details", "-statistics", "-json", "link", "show", channel],
            capture_output=True, text=True, timeout=5, check=False,
        ).stdout  # fmt: skip
        link = (json.loads(text) or [{}])[0] if text.strip() else {}
        info = link.get("linkinfo", {})
        out["kind"] = info.get("info_kind")
        data = info.get("info_data") or {}
        if "state" in data:
            out["can_state"] = data["state"]
        if "berr_counter" in data:
            out["berr_counter"] = data["berr_counter"]
    except (OSError, ValueError, subprocess.SubprocessError, IndexError, AttributeError):
        pass
    return out


def format_ping(r: dict[str, Any]) -> str:
    """The ping's figures as a test engineer reads them."""
    hb = r["heartbeat"]
    s = r["sensor"]
    c = r["counts"]
    rt = r["round_trip_us"]
    bus = r["bus"]
    state = bus.get("can_state") or bus.get("operstate") or bus.get("state")
    node = r.get("node")
    if node is None:
        head = [
            f"DAQ on {r['where']} ({r['station']}): heartbeat {r['heartbeat_state']} (counter {hb.get('counter')}, "
            f"watchdog trips {hb.get('watchdog_trips')}, rx errors {hb.get('rx_errors')})",
            f"  SENSOR   x {s['position_mm']:+.3f} mm, pa {s['pa_kpa']:.2f} kPa, pb {s['pb_kpa']:.2f} kPa, counter "
            f"{s['counter']}; status watchdog {s['status_watchdog']}, sensor fault {s['status_sensor_fault']}, "
            f"valve enabled {s['status_valve_enabled']}",
        ]
    else:
        ident = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in (node.get("identity") or {}).items())
        head = [
            f"DAQ on {r['where']} ({r['station']}): {node['what']}"
            + (f", NMT state {node['nmt_state']}" if node.get("nmt_state") else ""),
            *([f"  identity {ident}"] if ident else []),
            *[f"  {line}" for line in node.get("lines", [])],
            f"  sample   x {s['position_mm']:+.3f} mm, pa {s['pa_kpa']:.2f} kPa, pb {s['pb_kpa']:.2f} kPa",
        ]
    return "\n".join(
        [
            *head,
            f"  SYNC → {'SENSOR' if node is None else 'sample'} round trip over {r['syncs']} SYNCs: min "
            f"{rt['min']:.0f} µs, median {rt['median']:.0f} µs, max {rt['max']:.0f} µs",
            f"  counters frames sent {c['frames_tx']}, received {c['frames_rx']}; stale {c['stale_ticks']}, late "
            f"{c['late_frames']}, counter jumps {c['counter_jumps']}, checksum failures {c['checksum_failures']}, "
            f"error frames {c['error_frames']}, foreign frames {c['foreign_frames']}",
            f"  bus      {bus['interface']}/{bus['channel']}: {state}"
            + (f" ({bus['kind']})" if bus.get("kind") else "")
            + (f", error counters {bus['berr_counter']}" if bus.get("berr_counter") else ""),
            f"  valve    {r['valve']}",
        ]
    )
