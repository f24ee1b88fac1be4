"""``rig run --print-config`` (issue 20): the resolved profile as YAML, which runs the same run."""

from __future__ import annotations

import yaml
from helpers import REPO, read_signals, rig

SETS = ["--set", "duration_s=2", "--set", "metrics.window_s=1", "--set", "plant.payload_kg=3",
        "--set", "controller.params.arc.k2=500", "--set", "plant.params.fc_ext_n=45"]  # fmt: skip


def test_print_config_resolves_every_choice_and_writes_nothing(tmp_path):
    out = tmp_path / "r"
    r = rig("run", "paper/sine_025hz", "--controller", "arc", "--seed", "4", *SETS, "--out", out, "--print-config")
    assert r.returncode == 0, r.stderr
    assert not out.exists() and r.stderr == ""
    assert r.stdout.startswith("# the profile as `rig run` would use it") and "# overrides: duration_s=2" in r.stdout
    d = yaml.safe_load(r.stdout)
    assert d["seed"] == 4 and d["duration_s"] == 2.0 and d["backend"] == {"name": "sim"}
    assert d["controller"]["name"] == "arc" and d["controller"]["params"]["arc"]["k2"] == 500
    assert len(d["controller"]["params"]["arc"]) > 5  # every parameter, not only the one set
    assert d["plant"]["payload_kg"] == 3.0 and d["plant"]["params"]["fc_ext_n"] == 45.0
    assert d["plant"]["params"]["ps_pa"] == 6e5  # the preset's value, written out


def test_the_printed_profile_runs_the_same_run_bit_for_bit(tmp_path):
    args = ["paper/sine_025hz", "--controller", "arc", "--seed", "4", *SETS]
    printed = tmp_path / "resolved.yaml"
    printed.write_text(rig("run", *args, "--print-config").stdout)
    again = rig("run", printed, "--print-config").stdout
    assert again.split("\n", 1)[1] == printed.read_text().split("\n", 2)[2]  # a fixed point (less the header lines)
    ra = rig("run", *args, "--rerun", "off", "--out", tmp_path / "a")
    rb = rig("run", printed, "--rerun", "off", "--out", tmp_path / "b")
    assert ra.returncode in (0, 1) and rb.returncode == ra.returncode, ra.stdout + rb.stdout  # 2 s: criteria may fail
    a, b = read_signals(tmp_path / "a"), read_signals(tmp_path / "b")
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a if k != "t_wall_s")


def test_print_config_takes_the_stations_backend_and_says_the_station_is_still_needed():
    st = REPO / "profiles" / "stations" / "virtual_demo.yaml"
    r = rig("run", "paper/sine_025hz", "--station", st, "--print-config")
    assert r.returncode == 0, r.stderr
    d = yaml.safe_load(r.stdout)
    assert d["backend"] == {"name": "can", "interface": "virtual", "channel": "demo", "emulator": True}
    assert f"# station: {st}" in r.stdout and "give --station again" in r.stdout


def test_print_config_refuses_bad_input_in_one_line():
    r = rig("run", "paper/sine_025hz", "--set", "plant.payload_kg=-1", "--print-config")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "payload_kg" in r.stderr
