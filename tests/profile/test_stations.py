"""Station files (rig/profile/stations.py): schema-checked, named in every error, and the virtual one runs."""

from __future__ import annotations

from helpers import REPO, one_line, rig

from rig.record import files as records


def test_a_station_files_unknown_backend_is_reported_with_the_files_name(tmp_path):
    st = tmp_path / "bench.yaml"
    st.write_text("backend: {name: nosuch, channel: x}\n")
    for args in (["validate", st], ["run", "paper/sine_025hz", "--station", st, "--out", tmp_path / "r"]):
        line = one_line(rig(*args), 2)
        assert f"{st}: backend.name: unknown backend 'nosuch'" in line, line
    assert not (tmp_path / "r").exists()


# -- station files, version, provenance, small things ------------------------------------------------------------


def test_the_virtual_station_runs(tmp_path):
    station = REPO / "profiles/stations/virtual_demo.yaml"
    r = rig("run", REPO / "profiles/paper/sine_025hz.yaml", "--station", station, "--set", "duration_s=1",
            "--set", "metrics.window_s=0.5", "--rerun", "off", "--out", tmp_path / "r")  # fmt: skip
    assert r.returncode == 0, r.stderr
    rec = records.read_record(tmp_path / "r")
    assert rec["backend"]["name"] == "can" and rec["backend"]["interface"] == "virtual"
    assert rec["backend"]["emulator"]["ticks"] >= 1001


def test_station_files_validate_and_bad_ones_are_named(tmp_path):
    files = sorted((REPO / "profiles" / "stations").glob("*.yaml"))
    assert {f.stem for f in files} >= {"virtual_demo", "can0", "vcan0"}
    r = rig("validate", *files)
    assert r.returncode == 0 and r.stdout.count(": station, backend ") == len(files), r.stderr
    assert r.stdout.count(": station, backend canopen") == 1 and r.stdout.count(": station, backend dbc") == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("backend: {interface: socketcan, channel: can0, bitrate: 250000}\n")
    r = rig("validate", bad)
    assert r.returncode == 2 and "bad.yaml: backend: bus load" in r.stderr


def test_a_station_names_its_unit_under_test_and_a_bad_serial_is_one_line_naming_the_field(tmp_path):
    from rig.profile.stations import station_of

    st = tmp_path / "bench.yaml"
    st.write_text("name: bench-7\ndut: CYL-0042\nbackend: {name: sim}\n")
    assert (station_of(st).name, station_of(st).dut) == ("bench-7", "CYL-0042")
    st.write_text("backend: {name: sim}\n")
    assert (station_of(st).name, station_of(st).dut) == ("bench", None)  # the file's stem is its id
    for dut, words in (
        ('" CYL-1"', "dut: expected a non-empty printable string of at most 64 characters, no control characters"),
        ('"CYL\\x07"', "dut: expected a non-empty printable string"),
        ("0042x" * 13, "dut: expected a non-empty printable string of at most 64 characters, no control"),
        ("1234", 'dut: expected a string, got the number 1234; quote a serial of digits: dut: "1234"'),
    ):
        st.write_text(f"dut: {dut}\nbackend: {{name: sim}}\n")
        for args in (["validate", st], ["run", "paper/sine_025hz", "--station", st, "--out", tmp_path / "r"]):
            line = one_line(rig(*args), 2)
            assert f"{st}: {words}" in line, line
    assert not (tmp_path / "r").exists()
