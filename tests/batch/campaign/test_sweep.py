"""A campaign's sweeps (rig/batch/campaign/sweep.py): counted before they are built."""

from __future__ import annotations

import resource

import pytest
from helpers import REPO, one_line, rig_process

from rig.batch.campaign.spec import SweepSpec
from rig.batch.campaign.sweep import count_points, expand_sweep

# ---------------------------------------------------------------------------------------------------------------
# 1. a campaign's size is counted before it is built


def _limited_memory(limit_bytes: int):
    """A subprocess's address space capped: the unbounded grid of main fails with a MemoryError there instead of
    taking the machine's memory (23.6 GB and the OOM killer)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return limit


HUGE_GRID = """
schema_version: 1
name: huge
profiles: [{profile}]
sweep:
  grid:
    plant.payload_kg: {{start: 0, stop: 1, num: 100000}}
    plant.params.ps_pa: {{start: 5.0e+5, stop: 7.0e+5, num: 100000}}
"""


@pytest.mark.system
@pytest.mark.parametrize("extra", [["--dry-run"], []], ids=["dry-run", "run"])
def test_a_campaign_too_large_to_plan_is_refused_with_its_count_before_anything_is_built(tmp_path, extra):
    f = tmp_path / "huge.yaml"
    f.write_text(HUGE_GRID.format(profile=REPO / "profiles" / "paper" / "sine_025hz.yaml"))
    r = rig_process("campaign", f, "--out", tmp_path / "out", *extra, timeout=120, preexec_fn=_limited_memory(2 << 30))
    line = one_line(r, 2)
    assert line.startswith(f"rig: error: {f}: sweep: 10000000000 points × 1 profiles × 1 controllers × 1 seeds")
    assert "= 10000000000 runs" in line and "is available" in line
    assert not (tmp_path / "out").exists()  # refused by its count: the memory cap and the timeout catch a grid built


def test_the_count_of_a_sweep_is_the_product_of_its_blocks():
    spec = SweepSpec.model_validate(
        {
            "grid": {"a": [1, 2, 3], "b": {"start": 0, "stop": 1, "num": 5}},
            "zip": {"c": [1, 2], "d": [3, 4]},
            "lhs": {"n": 7, "params": {"e": {"uniform": [0, 1]}}},
        }
    )
    assert count_points(spec) == 3 * 5 * 2 * 7 == len(expand_sweep(spec)[1])
    assert count_points(None) == 1
