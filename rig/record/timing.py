"""A real-time run's timing in words: the headline that leads with the tail, and the budget's verdict. Light (no
numpy): ``rig show`` and the reports use it."""

from __future__ import annotations

from typing import Any


def timing_tail(lp: dict[str, Any]) -> str:
    """A real-time run's timing as its headline shows it: the worst tick and the counts first, the p99 last (the
    spin pins it near 1 µs whatever happens)."""
    text = f"worst tick {lp['late_max_us']:.0f} µs late"
    if lp.get("late_over_period") is not None:
        text += (
            f", ticks later than 50 µs / 200 µs / a period: {lp['late_over_50us']} / {lp['late_over_200us']} / "
            f"{lp['late_over_period']}"
        )
    return text + f", late p99 {lp['late_p99_us']:.1f} µs"


def timing_verdict_text(timing: dict[str, Any]) -> str:
    """``within budget (…)`` or ``OVER BUDGET: …`` — a real-time run's ``timing`` section in words."""
    b = timing.get("budget") or {}
    if timing.get("within_budget"):
        late_us, missed = b.get("late_max_us", 0), b.get("missed_ticks")
        return f"within budget (no tick later than {late_us:.0f} µs, at most {missed} missed)"
    return "OVER BUDGET: " + "; ".join(timing.get("over_budget") or [])


#: the I/O distributions of a real-time run's ``timing.io``, as ``rig show`` names them
IO_FIGURE_WORDS = (
    ("sync_period_us", "SYNC→SYNC period"),
    ("sync_to_sensor_us", "SYNC→sample received"),
    ("sample_to_actuation_us", "sample→command out"),
)


def io_lines(io: dict[str, Any] | None) -> list[str]:
    """A real-time run's I/O instants in words, one line a distribution it has: the median, then the tail in full
    (p99.9, min and max: a period's jitter shows at both ends)."""
    lines = []
    for key, words in IO_FIGURE_WORDS:
        d = (io or {}).get(key)
        if d:
            lines.append(
                f"{words} (µs)  p50 {d['p50']:.1f}, p99.9 {d['p999']:.1f}, min {d['min']:.1f}, max {d['max']:.1f}"
                f" ({d['n']} ticks)"
            )
    return lines
