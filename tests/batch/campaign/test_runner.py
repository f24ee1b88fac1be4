"""The campaign runner (rig/batch/campaign/runner.py): what a command wrote before bad input is removed."""

from __future__ import annotations

import pytest

from rig.batch.campaign.runner import removed_on_bad_input
from rig.core.errors import InputError


def test_what_a_command_wrote_before_bad_input_is_removed_and_nothing_else(tmp_path):
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "mine.txt").write_text("x")
    for d, resume in ((tmp_path / "new", False), (tmp_path / "kept", False), (tmp_path / "resumed", True)):
        d.mkdir(exist_ok=True)
        if resume:
            (d / "rows.jsonl").write_text("")
        with pytest.raises(InputError), removed_on_bad_input(d if d.name != "new" else d / "sub", resume):
            (d / "sub").mkdir()
            (d / "sub" / "campaign.json").write_text("{}")
            raise InputError("the scheduler has no worker")
    assert not (tmp_path / "new" / "sub").exists()
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["mine.txt"]
    assert (tmp_path / "resumed" / "rows.jsonl").exists()


# ---- a batch too small for a cluster runs in this process ----------------------------------------------------------
def test_a_small_batch_runs_here_unless_a_cluster_is_asked_for():
    from rig.batch.campaign.cluster import CLUSTER_START_S, RUN_COST_S, TICK_COST_S, in_process_note

    small = [{"ticks": 40001, "controller": "arnnc"}] * 24  # the robustness campaign cut to 24 plants: ~5 s of runs
    note = in_process_note(small, None, None, cores=2)
    assert note == (
        "24 runs, about 5.0 s of work: in this process (a LocalCluster of 2 workers pays for its ~3.5 s start above "
        "~7 s of runs; --workers N for one)"
    )
    assert 24 * (40001 * TICK_COST_S + RUN_COST_S) < CLUSTER_START_S * 2
    assert in_process_note(small, 2, None, cores=2) is None  # --workers: the user's choice
    assert in_process_note(small, None, "tcp://127.0.0.1:8786", cores=2) is None  # a scheduler: theirs
    assert in_process_note(small * 2, None, None, cores=2) is None  # 10 s of runs: two workers pay
    # more cores pay sooner: 8 workers save 7/8 of the runs' time against the same start
    assert in_process_note([{"ticks": 40001, "controller": "arnnc"}] * 24, None, None, cores=8) is None
    assert "never, on one core" in in_process_note(small * 10, None, None, cores=1)
    assert in_process_note([{"controller": "drc"}], None, None, cores=2).startswith("1 run, about 0.0 s")  # ~30 ms
    # runs whose cost the estimate does not know keep the cluster: real time, a station, another backend or
    # controller, the Python loop
    for other in (
        {"run_options": {"realtime": True}},
        {"run_options": {"station": "bench.yaml"}},
        {"run_options": {"backend": "can", "backend_options": {"interface": "virtual"}}},
        {"run_options": {"loop_engine": "python"}},
        {"data": {"backend": {"name": "can"}}},
        {"controller": "my_plugin:Ctl"},
    ):
        assert in_process_note([{**small[0], **other}], None, None, cores=2) is None, other


def test_a_small_campaign_runs_in_this_process_and_says_so(tmp_path):
    from rig.batch.campaign.runner import run_campaign
    from rig.batch.campaign.sweep import load_campaign

    c = tmp_path / "c.yaml"
    c.write_text(
        "schema_version: 1\nname: c\nprofiles: [paper/step]\ncontrollers: [baseline]\nseeds: [1, 2]\n"
        "overrides: [duration_s=1, metrics.window_s=0.5]\n"
    )
    said = []
    s = run_campaign(load_campaign(c), tmp_path / "o", progress=False, figures=False, announce=said.append)
    assert any(m.startswith("2 runs, about 0.1 s of work: in this process") for m in said), said
    assert s["cluster"] is None and s["workers"] == [] and s["counts"]["PASS"] + s["counts"]["FAIL"] == 2


def test_a_campaign_in_this_process_never_imports_dask(tmp_path):
    import subprocess
    import sys

    c = tmp_path / "c.yaml"
    c.write_text("schema_version: 1\nname: c\nprofiles: [paper/step]\ncontrollers: [baseline]\n"
                 "overrides: [duration_s=1, metrics.window_s=0.5]\n")  # fmt: skip
    code = (
        "import sys\nfrom rig.cli import main\n"
        f"status = main(['campaign', {str(c)!r}, '--out', {str(tmp_path / 'o')!r}, '--quiet', '--no-figures'])\n"
        "print(status, sorted(m for m in ('distributed', 'dask') if m in sys.modules))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.stdout.split("\n")[-2] in ("0 []", "1 []"), p.stdout + p.stderr


def test_a_campaigns_metrics_are_the_same_on_the_compiled_and_the_python_loop(tmp_path):
    import pyarrow.parquet as pq
    from helpers import rig

    c = tmp_path / "c.yaml"
    c.write_text(
        "schema_version: 1\nname: c\nprofiles: [paper/sine_025hz]\ncontrollers: [arnnc, baseline]\nseeds: [1, 2]\n"
        "overrides: [duration_s=2, metrics.window_s=1]\n"
        "sweep:\n  grid:\n    plant.params.fc_ext_n: {start: 30, stop: 50, step: 20}\n"
    )
    tables = {}
    for engine in ("python", "compiled"):
        r = rig("campaign", c, "--loop", engine, "--out", tmp_path / engine, "--quiet", "--no-figures")
        assert r.returncode in (0, 1), r.stderr
        tables[engine] = pq.read_table(tmp_path / engine / "campaign.parquet")
    a, b = tables["python"], tables["compiled"]
    assert a.num_rows == b.num_rows == 8
    varying = {"wall_s", "finished_utc", "worker", "speed_factor", "jit_compiles", "worker_seq"}
    metrics = [n for n in a.column_names if n.endswith(("_mm", "_pct", "_v", "_s")) and n not in varying]
    assert {"s1rms_mm", "s1m_mm", "du_rms_v", "convergence_s"} <= set(metrics)
    for name in [*metrics, "key", "outcome", "reason"]:
        assert a.column(name).to_pylist() == b.column(name).to_pylist(), name


@pytest.mark.system
@pytest.mark.parametrize("sig, status", [("SIGTERM", 143), ("SIGINT", 130)])
def test_a_campaign_in_this_process_stopped_by_a_signal_exits_with_it(tmp_path, sig, status):
    import json
    import signal
    import time

    from helpers import rig_popen

    c = tmp_path / "c.yaml"
    c.write_text(  # 30 runs of 40 s: about 6 s of work, so they run here
        "schema_version: 1\nname: c\nprofiles: [paper/sine_025hz]\ncontrollers: [baseline]\nseeds: [1, 2, 3]\n"
        "sweep:\n  grid:\n    plant.params.fc_ext_n: {start: 30, stop: 48, step: 2}\n"
    )
    out = tmp_path / "o"
    p = rig_popen("campaign", c, "--out", out, "--no-figures")
    deadline = time.monotonic() + 240
    while not ((out / "rows.jsonl").is_file() and (out / "rows.jsonl").read_text().count("\n") >= 1):
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.05)
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=240)
    assert "in this process" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert p.returncode == status, err
    assert summary["interrupted"] and summary["interrupted_by"] == sig and summary["cluster"] is None
