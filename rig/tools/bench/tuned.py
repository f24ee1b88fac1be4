"""``rig bench --tuned``: tuned gains against the hand-tuned set of suite_realistic.yaml."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path
from typing import Any

from rig.batch.suite import load_suite
from rig.profile.catalog import shipped
from rig.record.schema import ran_to_end
from rig.tools.bench.common import say


def tuned_comparison(best_file: Path, seeds: tuple[int, ...] = (1, 2, 3), quiet: bool = False) -> dict:
    """The 8 paper cases on the realistic preset, seeds 1–3: DRC/ARC/ARNNC with suite_realistic.yaml's gains and
    ARC/ARNNC with ``best_file``'s on top; mean s1rms per controller."""
    import yaml

    from rig.batch.campaign.runner import run_campaign
    from rig.batch.campaign.sweep import load_campaign
    from rig.profile.overrides import load_overrides_file

    suite = load_suite(shipped("paper/suite_realistic"))
    tuned = load_overrides_file(best_file)
    out: dict[str, Any] = {"best_file": str(best_file), "seeds": list(seeds)}
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmpd:
        tmp = Path(tmpd)
        for label, ctls, extra in (("hand", ["drc", "arc", "arnnc"], ()), ("tuned", ["arc", "arnnc"], tuned)):
            spec = {
                "schema_version": 1,
                "name": f"compare_{label}",
                "profiles": [str(p.source) for p in suite.profiles],
                "controllers": ctls,
                "seeds": list(seeds),
                "overrides": list(suite.spec.overrides) + list(extra),
            }
            p = tmp / f"{label}.yaml"
            p.write_text(yaml.safe_dump(spec))
            say(f"bench: {label} gains, {len(ctls)} controllers × 8 cases × seeds {list(seeds)}", quiet)
            s = run_campaign(load_campaign(p), tmp / label, progress=False, figures=False, announce=lambda m: None)
            import pyarrow.parquet as pq4

            rows = pq4.read_table(tmp / label / "campaign.parquet").to_pylist()
            out[label] = {
                c: {
                    "mean_s1rms_mm": statistics.fmean(
                        r["s1rms_mm"] for r in rows if r["controller"] == c and r["s1rms_mm"] is not None
                    ),
                    "errors": sum(
                        1 for r in rows if r["controller"] == c and not ran_to_end(r["outcome"], r.get("ended_by"))
                    ),
                    "per_case": {
                        prof.name: statistics.fmean(
                            r["s1rms_mm"]
                            for r in rows
                            if r["controller"] == c and r["profile"] == prof.name and r["s1rms_mm"] is not None
                        )
                        for prof in suite.profiles
                    },
                }
                for c in ctls
            }
            out[label]["counts"] = s["counts"]
    return out


def format_tuned(r: dict) -> str:
    h, t = r["hand"], r["tuned"]
    lines = [
        f"tuned ({r['best_file']}) against suite_realistic.yaml's gains, 8 cases × seeds {r['seeds']}, mean s1rms:"
    ]
    lines.append(f"  drc   hand {h['drc']['mean_s1rms_mm']:.4f} mm")
    for c in ("arc", "arnnc"):
        ch = (t[c]["mean_s1rms_mm"] / h[c]["mean_s1rms_mm"] - 1) * 100
        lines.append(
            f"  {c:5s} hand {h[c]['mean_s1rms_mm']:.4f} mm   tuned {t[c]['mean_s1rms_mm']:.4f} mm   ({ch:+.1f} %; "
            f"errors {h[c]['errors']} / {t[c]['errors']})"
        )
    order = t["arnnc"]["mean_s1rms_mm"] < t["arc"]["mean_s1rms_mm"] < h["drc"]["mean_s1rms_mm"]
    lines.append(f"  ordering ARNNC < ARC < DRC with the tuned gains: {'kept' if order else 'NOT kept'}")
    lines.append("  per case, mean over seeds (mm): case: drc hand | arc hand → tuned | arnnc hand → tuned")
    for case in h["drc"]["per_case"]:
        lines.append(
            f"    {case:17s} {h['drc']['per_case'][case]:7.3f} | {h['arc']['per_case'][case]:7.3f} → "
            f"{t['arc']['per_case'][case]:7.3f} | {h['arnnc']['per_case'][case]:7.3f} → "
            f"{t['arnnc']['per_case'][case]:7.3f}"
        )
    return "\n".join(lines)
