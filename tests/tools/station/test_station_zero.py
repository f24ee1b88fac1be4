"""``rig daq zero`` (rig/tools/station/zero.py): the offsets from settled readings and the true values (a quantity
not given keeps its old offset; one beyond its bounds is refused), the ``zero:`` line, the station file's text with
only the rig's zero replaced, the files it refuses to write, and the readings settled on the DAQ emulator (python-can's
in-process virtual bus)."""

from __future__ import annotations

import itertools
import os

import pytest

from rig.core.errors import BenchError, InputError
from rig.core.yamlio import load_yaml_text
from rig.profile.catalog import shipped
from rig.profile.stations import ZeroSpec, station_of
from rig.tools.station.session import EMULATOR_X0_M, bench_for
from rig.tools.station.zero import (
    COMMENT,
    measure,
    now_utc,
    offsets,
    replace_zero,
    writable_station,
    write_zero,
    zero_line,
)

WHEN = "2024-05-01T12:00:00Z"
SETTLED = {"position_m": 0.0012, "pa_pa": 101_800.0, "pb_pa": 100_900.0}
_ch = itertools.count()


def _zero(**kw) -> ZeroSpec:
    return ZeroSpec(
        **{
            "position_m": 0.001,
            "pa_pa": -1234.5,
            "pb_pa": 0.1 + 0.2,
            "measured_utc": WHEN,
            "note": "n: with a colon",
            **kw,
        }
    )


def test_offsets_are_what_the_sensors_read_over_what_they_should_and_say_so():
    z = offsets(SETTLED, position_m=0.001, pressure_pa=101_325.0, old=None, when=WHEN)
    assert (
        z.position_m == pytest.approx(0.0002) and z.pa_pa == pytest.approx(475.0) and z.pb_pa == pytest.approx(-425.0)
    )
    assert z.measured_utc == WHEN
    assert z.note == (
        "at rest, valve centred: x read 1.2000 mm for 1 mm; pa read 101.800 kPa, pb 100.900 kPa for 101.325 kPa"
    )


def test_a_quantity_not_given_keeps_the_stations_old_offset():
    old = ZeroSpec(position_m=-0.0005, pa_pa=50.0, pb_pa=-20.0)
    z = offsets(SETTLED, position_m=None, pressure_pa=101_325.0, old=old, when=WHEN)
    assert z.position_m == -0.0005 and z.pa_pa == pytest.approx(475.0)
    z = offsets(SETTLED, position_m=0.0, pressure_pa=None, old=old, when=WHEN)
    assert (z.position_m, z.pa_pa, z.pb_pa) == (pytest.approx(0.0012), 50.0, -20.0)
    assert z.note == "at rest, valve centred: x read 1.2000 mm for 0 mm"


@pytest.mark.parametrize(
    ("position_m", "pressure_pa", "words"),
    [
        (
            -0.05,
            None,
            "rig daq zero: the position offset would be +51.200 mm, beyond ±50 mm: a sensor this far off "
            "needs calibrating, not zeroing (is the true value you gave what it holds now? x read 1.2000 mm "
            "for -50 mm)",
        ),
        (None, 600_000.0, "rig daq zero: the pa offset would be -498.200 kPa, beyond ±100 kPa"),
    ],
)
def test_an_offset_beyond_its_bounds_is_refused_naming_the_sensor(position_m, pressure_pa, words):
    with pytest.raises(InputError) as e:
        offsets(SETTLED, position_m, pressure_pa, None, WHEN)
    assert str(e.value).startswith(words)


def test_the_zero_line_is_one_flow_line_under_the_rigs_comment_that_reads_back_exactly():
    z = _zero()
    text = zero_line(z)
    comment, line, end = text.split("\n")
    assert end == "" and comment.startswith(f"{COMMENT} ({WHEN}): sensor offsets at rest")
    assert line.startswith("zero: {position_m: 0.001, ")
    assert load_yaml_text(text, "z.yaml") == {"zero": z.model_dump()}  # 0.30000000000000004 too


def test_replace_zero_appends_the_zero_to_a_station_that_has_none():
    z = _zero()
    assert replace_zero("name: a\nbackend: {interface: virtual}\n", z) == "name: a\nbackend: {interface: virtual}\n" + (
        zero_line(z)
    )
    assert replace_zero("name: a", z) == "name: a\n" + zero_line(z)  # no newline at the end: one is added


def test_replace_zero_replaces_the_block_and_the_rigs_comment_and_keeps_every_other_line():
    before = (
        "# my bench\nname: a\n# rig daq zero (2020-01-01T00:00:00Z): old\nzero:\n  position_m: 0.5e-3\n\n"
        "  # inside the block\n  pa_pa: 3\n# about the backend\nbackend: {interface: virtual}  # inline\n"
    )
    after = replace_zero(before, _zero())
    assert after == (
        "# my bench\nname: a\n" + zero_line(_zero()) + "# about the backend\nbackend: {interface: virtual}  # inline\n"
    )
    assert replace_zero(after, _zero(pa_pa=7.0)).count("zero:") == 1  # again: replaced, not added to


def test_write_zero_writes_the_file_keeping_its_comments_and_data(tmp_path):
    st = tmp_path / "bench.yaml"
    original = "# keep me\nschema_version: 1\nname: bench\nbackend: {interface: virtual, channel: z}  # and me\n"
    st.write_text(original)
    write_zero(st, _zero())
    assert st.read_text() == original + zero_line(_zero())
    assert station_of(st).zero == _zero()
    assert [p.name for p in tmp_path.iterdir()] == ["bench.yaml"]  # atomic: no temporary file left beside it


def test_a_zero_the_rig_cannot_replace_line_by_line_is_refused_and_the_file_left_alone(tmp_path):
    st = tmp_path / "odd.yaml"
    # "zero:" starts a line, but inside the backend's flow mapping: it is not the station's zero
    text = "schema_version: 1\nname: odd\nbackend: {interface: virtual, channel: z,\nzero: {position_m: 0.1}\n}\n"
    st.write_text(text)
    with pytest.raises(InputError, match="its zero: section is written in a way the rig cannot replace line by line"):
        write_zero(st, _zero())
    assert st.read_text() == text


def test_a_zero_block_the_rig_cannot_replace_is_named_as_such_not_as_malformed_yaml(tmp_path):
    st = tmp_path / "anchored.yaml"
    text = (
        "schema_version: 1\nname: a\nbackend: {interface: virtual, channel: z}\nzero: &z {position_m: 0.001}\n"
        "other: *z\n"
    )
    st.write_text(text)
    with pytest.raises(InputError) as e:
        write_zero(st, _zero())
    assert st.read_text() == text  # holds: nothing written
    assert "cannot replace line by line" in str(e.value)  # it said "line 6 ...: malformed YAML: undefined alias 'z'"


def test_a_zero_through_a_symlink_goes_into_the_file_it_names(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "bench.yaml"
    target.write_text("schema_version: 1\nname: bench\nbackend: {interface: virtual, channel: z}\n")
    link = tmp_path / "bench.yaml"
    link.symlink_to("real/bench.yaml")
    assert writable_station(link) == target
    write_zero(link, _zero())
    assert link.is_symlink() and "zero:" in target.read_text()


def test_a_shipped_station_or_one_that_is_no_file_is_refused_before_measuring(tmp_path):
    with pytest.raises(InputError, match=r"a station shipped with the rig; copy it to a file of your own \(cp "):
        writable_station(shipped("stations/virtual_demo"))
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(InputError, match=r"^--station .*dir\.yaml: cannot write it \(not a regular file\)$"):
        writable_station(tmp_path / "dir.yaml")
    (tmp_path / "link.yaml").symlink_to("dir.yaml")
    with pytest.raises(InputError, match=r"link\.yaml → .*dir\.yaml: cannot write it"):  # both named
        writable_station(tmp_path / "link.yaml")


def _station(tmp_path, text: str = ""):
    ch = f"zero-{next(_ch)}-{os.getpid()}"
    p = tmp_path / "st.yaml"
    p.write_text(f"schema_version: 1\nname: st\nbackend: {{interface: virtual, channel: {ch}, emulator: true}}\n{text}")
    return bench_for(station_of(p), {}, "rig daq zero", zero=False), ch


def test_measure_waits_for_rest_with_the_valve_centred_and_returns_the_means(tmp_path):
    bench, _ = _station(tmp_path)
    fig = measure(bench, hold_s=0.2, timeout_s=5.0)
    assert fig["settled"] is True and fig["position_m"] == pytest.approx(EMULATOR_X0_M, abs=5e-4)
    assert fig["pa_pa"] > 1e5 and fig["pb_pa"] > 1e5 and fig["ticks"] >= 200  # a whole hold window at least
    assert fig["spread_position_m"] <= 2e-4  # the station's start: tolerance (the default)


def test_a_piston_that_creeps_is_a_bench_error_naming_the_station(tmp_path):
    bench, ch = _station(tmp_path, "plant: {params: {u_null_v: 5.6}}\n")  # a null far from the centre: it creeps
    with pytest.raises(
        BenchError,
        match=rf"^station st \(virtual/{ch}\): not at rest after 0\.5 s with the valve "
        r"centred: the position moved",
    ):
        measure(bench, hold_s=0.2, timeout_s=0.5)


def test_now_utc_is_an_iso_time_in_utc():
    t = now_utc()
    assert t.endswith("Z") and t[4] == "-" and t[10] == "T"
