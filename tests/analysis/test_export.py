"""rig export (rig/analysis/export.py): CSV, MAT, Parquet and MF4 read back equal."""

from __future__ import annotations

import html
import json
import re
from datetime import datetime

import numpy as np
import scipy.io
from helpers import read_signals

from rig.analysis.export import export_run, read_csv
from rig.cli import main
from rig.record.read import open_run
from rig.record.units import unit_of, words_of

# -- rig export ------------------------------------------------------------------------------------------------------


def test_export_csv_mat_parquet_mf4_read_back_equal(sim_run, tmp_path):
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq
    from asammdf import MDF

    r = open_run(sim_run.out_dir)
    sig = read_signals(sim_run.out_dir)
    path, n_cols, n_rows = export_run(r, "csv", tmp_path / "s.csv")
    assert (n_cols, n_rows) == (len(sig), len(sig["tick"]))
    header = path.read_text().splitlines()[0]
    assert header.split(",")[:3] == ['"tick"', '"t_s"', '"ref_x_m"'] and "[" not in header  # the unit is in the name
    types = {f.name: f.type for f in pacsv.read_csv(path).schema}
    assert all(types[k] == "double" for k in sig if sig[k].dtype.kind == "f"), types  # floats stay floats
    back = read_csv(path)
    assert list(back) == list(sig)
    for k in sig:
        assert np.array_equal(back[k], sig[k]), k  # bit for bit
    path, _, _ = export_run(r, "mat", tmp_path / "s.mat")
    m = scipy.io.loadmat(path, simplify_cells=True)
    for k in sig:
        assert np.array_equal(np.ravel(m[k]), sig[k]), k
    assert m["units"]["y_x_m"] == "m" and m["record"]["controller"]["name"] == "arnnc"
    assert m["descriptions"]["true_xi"] == words_of("true_xi") and "spool" in m["descriptions"]["true_xi"]
    assert m["record"]["seed"] == 4 and json.loads(m["record_json"])["outcome"] == sim_run.outcome
    path, _, _ = export_run(r, "parquet", tmp_path / "s.parquet", timing=True)
    t = pq.read_table(path)
    assert t.column("late_us").to_numpy().shape == sig["tick"].shape
    assert json.loads(t.schema.metadata[b"rig.record"])["seed"] == 4
    for k in sig:
        assert np.array_equal(t.column(k).to_numpy(), sig[k]), k
    path, _, _ = export_run(r, "mf4", tmp_path / "s.mf4")
    with MDF(path) as mdf:
        for k in ("y_x_m", "y_pa_pa", "u_v", "ctrl_theta1"):
            ch = mdf.get(k)
            assert ch.unit == unit_of(k) and np.array_equal(ch.samples, sig[k]), k
            assert ch.comment == words_of(k), k  # the channel says what it is
            assert np.array_equal(ch.timestamps, sig["t_s"])
        text = html.unescape(re.search(r"<TX>(.*)</TX>", mdf.header.comment, re.S).group(1))  # MDF 4's XML comment
        assert json.loads(text)["controller"] == "arnnc"
        started = sim_run.record["started_utc"].replace("Z", "+00:00")
        assert mdf.header.start_time == datetime.fromisoformat(started)  # the run's start, not the export's


def test_export_cli_columns_and_bad_input(sim_run, tmp_path, capsys):
    out = tmp_path / "few.csv"
    assert main(["export", str(sim_run.out_dir), "--columns", "t_s,y_x_m,u_v", "-o", str(out)]) == 0
    assert read_csv(out).keys() == {"t_s", "y_x_m", "u_v"}
    assert main(["export", str(sim_run.out_dir), "--columns", "t_s,nope"]) == 2
    assert main(["export", str(sim_run.out_dir), "-f", "mat", "-o", str(tmp_path / "x.csv")]) == 2
    assert "nope" in capsys.readouterr().err
