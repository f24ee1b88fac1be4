"""rig.cli.export: rig export RUN_DIR — the line it prints for what it wrote, --format, --out, --columns and --timing,
and the options it refuses without writing anything. The run is a 1 s lockstep run on the sim."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import SHORT_PROFILE, make_profile, one_line, read_signals, rig

from rig.analysis.export import FORMATS
from rig.cli import build_parser
from rig.cli import export as cli_export
from rig.run.plan import RunRequest
from rig.run.supervisor import run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("export") / "r"
    res = run(RunRequest(make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"]), controller="baseline",
                         out_dir=d, rerun="off"))  # fmt: skip
    assert res.outcome == "PASS", res.reason
    return d


@pytest.fixture
def fresh(run_dir, tmp_path):
    """A copy of the run to write into."""
    d = tmp_path / "r"
    shutil.copytree(run_dir, d)
    return d


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.reader(f))


def test_the_default_is_every_signal_as_csv_beside_the_run(fresh):
    r = rig("export", fresh)
    assert r.returncode == 0, r.stderr
    path = fresh / "r.csv"
    n_cols = len(read_signals(fresh))
    rows = _rows(path)
    assert len(rows) == 1002 and len(rows[0]) == n_cols  # a header, then one row per tick
    assert r.stdout == f"{path}: {n_cols} signals × 1001 ticks (csv, {path.stat().st_size / 1e6:.1f} MB)\n"


def test_columns_in_the_order_given_and_the_timing_columns_with_timing(fresh, tmp_path):
    out = tmp_path / "few.csv"
    r = rig("export", fresh, "--columns", " u_v, tick ", "-o", out)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert rows[0] == ["u_v", "tick"] and [int(x[1]) for x in rows[1:4]] == [0, 1, 2]
    assert r.stdout.startswith(f"{out}: 2 signals × 1001 ticks (csv, ")
    # the timing columns are columns to choose among with --timing, and unknown without it
    assert "no column 'late_us'" in one_line(rig("export", fresh, "--columns", "tick,late_us", "-o", out), 2)
    r = rig("export", fresh, "--columns", "tick,late_us,work_us", "--timing", "-o", out)
    assert r.returncode == 0, r.stderr
    assert _rows(out)[0] == ["tick", "late_us", "work_us"]
    r = rig("export", fresh, "--timing", "-o", out)
    assert _rows(out)[0][-2:] == ["late_us", "work_us"] and r.stdout.startswith(
        f"{out}: {len(read_signals(fresh)) + 2} "
    )


@pytest.mark.parametrize("fmt", ["mat", "parquet"])
def test_the_other_formats_into_a_directory_take_the_default_name(fresh, tmp_path, fmt):
    r = rig("export", fresh, "-f", fmt, "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    path = tmp_path / f"r.{fmt}"
    assert r.stdout.startswith(f"{path}: ") and f"× 1001 ticks ({fmt}, " in r.stdout
    if fmt == "parquet":
        table = pq.read_table(path)
        assert table.num_rows == 1001 and np.array_equal(table.column("u_v").to_numpy(), read_signals(fresh)["u_v"])
    else:
        from scipy.io import loadmat

        assert loadmat(path)["u_v"].shape == (1001, 1)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--columns", "u_v,volts"], "--columns: no column 'volts' in "),
        (["--columns", ","], "--columns: expected column names (rig show --json lists them), comma-separated"),
        (["--format", "xlsx"], "argument --format/-f: invalid choice: 'xlsx'"),
        (["--out", "{tmp}/no/such/x.csv"], "no such directory"),
        (["--out", "{tmp}/x.txt"], "x.txt: expected a .csv file for --format csv"),
        (["-f", "mat", "-o", "{tmp}/x.csv"], "x.csv: expected a .mat file for --format mat"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_is_written(run_dir, tmp_path, args, words):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    before = sorted(run_dir.iterdir())
    assert words in one_line(rig("export", run_dir, *args), 2)
    assert sorted(run_dir.iterdir()) == before and list(tmp_path.iterdir()) == []


def test_a_directory_that_is_not_a_run_is_exit_2(tmp_path):
    assert str(tmp_path) in one_line(rig("export", tmp_path), 2)
    assert list(tmp_path.iterdir()) == []


def test_the_options_and_their_defaults():
    a = build_parser(["export"]).parse_args(["export", "R"])
    assert (a.run, a.format, a.out, a.columns, a.timing) == ("R", "csv", None, None, False)
    assert a.handler is cli_export.cmd_export
    choices = next(x for x in build_parser(["export"])._subparsers._group_actions[0].choices["export"]._actions
                   if x.dest == "format").choices  # fmt: skip
    assert tuple(choices) == FORMATS
