"""The metrics of a run (rig/core/metrics.py): each named once, a number or null."""

from __future__ import annotations

import json

import numpy as np
from helpers import SHORT_PROFILE, make_profile

from rig.batch.campaign.spec import METRIC_COLUMNS
from rig.core import metrics
from rig.run.plan import RunRequest
from rig.run.supervisor import run

# ---------------------------------------------------------------------------------------------------------------
# 10. every metric once, its prefix once


def test_a_record_names_each_metric_once_and_the_true_prefix_once(short_profile, tmp_path):
    res = run(RunRequest(short_profile, out_dir=tmp_path / "r", rerun="off"))
    names = set(json.loads((tmp_path / "r" / "record.json").read_text())["metrics"])
    assert names == {*metrics.TRACKING_METRICS, "du_rms_v", "convergence_window_s"}
    assert not [n for n in names if n.startswith("true_true_")]
    # a sim run has every one (a 3 s run cannot show convergence in a 2 s rolling window: that one is null)
    assert all(res.record["metrics"][n] is not None for n in metrics.TRACKING_METRICS if "convergence" not in n)
    assert len(METRIC_COLUMNS) == len(set(METRIC_COLUMNS)) and set(METRIC_COLUMNS) == names


def test_tracking_metrics_of_one_signal_are_its_four_names_with_the_prefix():
    t = np.arange(3001) * 1e-3
    out = metrics.tracking_metrics(t, np.full_like(t, 1e-3), 1.0, 0.05, 3.0, prefix="true_")
    assert set(out) == {f"true_{m}" for m in metrics.ERROR_METRICS}


# ---------------------------------------------------------------------------------------------------------------
# 11. minor: a metric is a number or null, never a string


def test_a_relative_error_that_overflows_is_null_not_the_string_inf(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["reference.amplitude_m=1e-320"])
    run(RunRequest(prof, out_dir=tmp_path / "r", rerun="off"))
    m = json.loads((tmp_path / "r" / "record.json").read_text())["metrics"]
    assert m["s1r_pct"] is None and m["true_s1r_pct"] is None
    assert m["s1rms_mm"] is not None
    assert not [k for k, v in m.items() if isinstance(v, str)]
