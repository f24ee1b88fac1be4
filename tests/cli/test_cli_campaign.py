"""rig.cli.campaign: the options rig campaign takes and refuses (the cluster's above all), the plan a dry run prints,
the bench and run options every task takes, and what a small campaign prints and writes.

The campaign that runs is on a plant outside the run (a DaqEmulator on python-can's in-process virtual bus, as an
external ``rig daq-emulator`` is): its runs go one after another in this process, with no Dask cluster to start."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pytest
from helpers import SHORT_PROFILE, one_line, rig

from rig.cli import build_parser
from rig.cli import campaign as cli_campaign
from rig.cli.campaign import cluster_choice, on_bench
from rig.core.errors import InputError


@pytest.fixture
def camp(tmp_path):
    """A campaign of two 1 s profiles (alpha, omega) × baseline × seeds 1 and 2."""
    for name in ("alpha", "omega"):
        (tmp_path / f"{name}.yaml").write_text(SHORT_PROFILE.replace("name: short", f"name: {name}"))
    p = tmp_path / "c.yaml"
    p.write_text(
        f"schema_version: 1\nname: c\nprofiles: [{tmp_path / 'alpha.yaml'}, {tmp_path / 'omega.yaml'}]\n"
        "controllers: [baseline]\nseeds: [1, 2]\noverrides: [duration_s=1, metrics.window_s=0.5]\n"
    )
    return p


@pytest.fixture(scope="module")
def outside_plant():
    """A DaqEmulator on a virtual channel of this process, and a station file naming it (its plant simulated)."""
    from rig.drivers.can.emulator import DaqEmulator
    from rig.plant.params import PlantParams

    ch = f"cli-campaign-{os.getpid()}"
    emu = DaqEmulator({"interface": "virtual", "channel": ch}, PlantParams(), 1e-3, 600_000, 1, -0.05)
    emu.start()
    yield ch
    emu.stop()


def _args(*argv):
    return build_parser(["campaign"]).parse_args(["campaign", *map(str, argv)])


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--retry-errors"], "--retry-errors: only with --resume DIR"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers and --scheduler: give only one"),
        (["--workers", "0"], "--workers: must be >= 1, got 0"),
        (["--jobs", "0"], "--workers: must be >= 1, got 0"),  # the same option under rig suite's name
        (["--scheduler", " "], "--scheduler: empty address"),
        (["--scheduler", "tcp://nowhere"], "expected a Dask scheduler address such as tcp://HOST:8786"),
        (["--connect-timeout", "0"], "--connect-timeout: must be > 0, got 0.0"),
        (["--connect-timeout", "inf"], "--connect-timeout: must be > 0, got inf"),
        (["--scheduler-file", "{tmp}/none.json"], "none.json: no such file"),
        (["--keep", "everything"], "argument --keep: invalid choice: 'everything'"),
        (["--out", "{tmp}/o", "--resume", "{tmp}/o"], "argument --resume: not allowed with argument --out"),
        (["-k", "nothing_like_it"], "-k 'nothing_like_it': selects none of the campaign's 4 runs"),
        (["--maxfail", "0"], "--maxfail: must be >= 1, got 0"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(camp, tmp_path, args, words):
    before = sorted(tmp_path.iterdir())
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert words in one_line(rig("campaign", camp, *args, cwd=tmp_path), 2)
    assert sorted(tmp_path.iterdir()) == before


def test_a_scheduler_nothing_answers_at_is_refused_before_anything_is_written(camp, tmp_path):
    port = _closed_port()
    line = one_line(rig("campaign", camp, "--scheduler", f"tcp://127.0.0.1:{port}", cwd=tmp_path), 2)
    assert f"--scheduler tcp://127.0.0.1:{port}: no Dask scheduler answers at tcp://127.0.0.1:{port}" in line
    assert not (tmp_path / "logs").exists()


def test_cluster_choice_is_what_the_runner_takes():
    assert cluster_choice(_args("c.yaml")) == {
        "workers": None, "scheduler": None, "scheduler_file": None, "connect_timeout_s": 10.0,
    }  # fmt: skip
    assert cluster_choice(_args("c.yaml", "--workers", "3", "--connect-timeout", "2.5")) == {
        "workers": 3, "scheduler": None, "scheduler_file": None, "connect_timeout_s": 2.5,
    }  # fmt: skip
    with pytest.raises(InputError, match="--workers and --scheduler-file: give only one"):
        cluster_choice(_args("c.yaml", "--workers", "3", "--scheduler-file", "s.json"))


def test_a_dry_run_prints_the_plan_and_writes_nothing(camp, tmp_path):
    r = rig("campaign", camp, "--dry-run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "campaign c: 1 points × 2 profiles, 1 controllers, 4 runs"
    assert not (tmp_path / "logs").exists()
    # --json: stdout is kept for the JSON alone, so the plan's line goes to stderr
    r = rig("campaign", camp, "--dry-run", "--json", cwd=tmp_path)
    assert r.returncode == 0 and "campaign c: 1 points × 2 profiles" in r.stderr
    assert "campaign c:" not in r.stdout


def test_a_dry_run_names_what_it_sweeps(tmp_path):
    r = rig("campaign", "campaigns/gain_sweep", "--dry-run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    head = r.stdout.splitlines()[0]
    assert head.startswith("campaign gain_sweep: ") and " runs (swept: k2_factor, " in head


def test_on_the_sim_the_tasks_take_no_run_options_of_the_command_line(camp):
    from rig.batch.campaign.sweep import load_campaign

    tasks = load_campaign(camp, ()).tasks
    bench, ro = on_bench(_args(camp), "rig campaign c", tasks, {"workers": 2})
    assert not bench.real_plant and not bench.serialised and ro == {}  # the profiles' own choice
    bench, ro = on_bench(_args(camp, "--backend", "sim"), "rig campaign c", tasks, {"workers": 2})
    assert ro["backend"] == "sim" and ro["readout"] == "off"  # on Dask workers: no terminal to show a readout on
    assert ro["realtime"] is False and ro["station"] is None


def test_a_campaign_on_a_plant_outside_the_run_prints_its_table_and_writes_its_files(
    camp, tmp_path, outside_plant, capsys
):
    st = tmp_path / "st.yaml"
    st.write_text(f"schema_version: 1\nname: ext\nsimulated_plant: true\nstart: {{kind: none}}\n"
                  f"backend: {{interface: virtual, channel: {outside_plant}}}\n")  # fmt: skip
    out = tmp_path / "co"
    status = cli_campaign.cmd_campaign(_args(camp, "--station", st, "--workers", "2", "-k", "alpha", "--out", out,
                                             "--quiet", "--no-figures"))  # fmt: skip
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "--workers 2 ignored, the runs go one after another in this process" in captured.err
    lines = captured.out.splitlines()
    assert lines[0] == "campaign c: 1 points × 2 profiles, 1 controllers, 4 runs"
    assert lines[1].split()[:6] == ["controller", "n", "pass", "PASS", "FAIL", "ERROR"]
    assert next(ln for ln in lines if ln.startswith("baseline")).split()[1:5] == ["2", "100.0%", "2", "0"]
    assert any(ln.startswith("2/4 runs: 2 PASS, 0 FAIL, 0 ERROR, 0 ABORTED; ") for ln in lines)
    assert f"the rest: rig campaign {camp} --resume {out}" in lines  # -k deselected profile omega
    assert f"table: {out / 'campaign.parquet'}   summary: {out / 'summary.md'}   figures: 0" in lines
    assert lines[-1].startswith("query: ") and str(out / "campaign.parquet") in lines[-1]
    rows = [json.loads(ln) for ln in (out / "rows.jsonl").read_text().splitlines()]
    assert sorted((r["profile"], r["seed"], r["outcome"]) for r in rows) == [("alpha", 1, "PASS"), ("alpha", 2, "PASS")]
    assert (out / "summary.md").is_file() and (out / "campaign.parquet").is_file()


def test_a_campaigns_rows_summary_and_records_name_the_unit_under_test(camp, tmp_path, outside_plant, capsys):
    import pyarrow.parquet as pq

    st = tmp_path / "st.yaml"
    st.write_text(f"schema_version: 1\nname: ext\ndut: CYL-0042\nsimulated_plant: true\nstart: {{kind: none}}\n"
                  f"backend: {{interface: virtual, channel: {outside_plant}}}\n")  # fmt: skip
    out = tmp_path / "co"
    status = cli_campaign.cmd_campaign(_args(camp, "--station", st, "-k", "alpha", "--out", out, "--quiet",
                                             "--no-figures", "--keep", "signals", "--operator", "alice"))  # fmt: skip
    assert status == 0, capsys.readouterr().err
    want = {"dut": "CYL-0042", "operator": "alice", "station": "ext"}
    table = pq.read_table(out / "campaign.parquet")
    assert all(str(table.schema.field(k).type) == "string" for k in want)
    rows = table.to_pylist()
    assert len(rows) == 2 and all({k: r[k] for k in want} == want for r in rows)
    assert all(json.loads((Path(r["run_dir"]) / "record.json").read_text())["uut"] == want for r in rows)
    assert json.loads((out / "summary.json").read_text())["uut"] == want
    assert "\nUnit under test: DUT CYL-0042 · operator alice · station ext.\n" in (out / "summary.md").read_text()
    # the rest, resumed with another --dut: each row keeps its own, and the summary says both
    status = cli_campaign.cmd_campaign(_args(camp, "--station", st, "--resume", out, "--quiet", "--no-figures",
                                             "--dut", "SN-2"))  # fmt: skip
    assert status == 0, capsys.readouterr().err
    rows = pq.read_table(out / "campaign.parquet").to_pylist()
    assert sorted((r["profile"], r["dut"], r["operator"]) for r in rows) == [
        ("alpha", "CYL-0042", "alice"), ("alpha", "CYL-0042", "alice"), ("omega", "SN-2", None), ("omega", "SN-2", None)
    ]  # fmt: skip
    md = (out / "summary.md").read_text()
    assert (
        "\nUnit under test: DUT CYL-0042 (2 runs), SN-2 (2 runs) · operator alice (2 runs), not given (2 runs) · "
        "station ext.\n"
    ) in md
