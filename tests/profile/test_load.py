"""Loading a profile (rig/profile/load.py): what is not a profile, loose coercions and values that would overflow
are refused in one line that names the value without echoing it whole."""

from __future__ import annotations

import pytest
from helpers import (
    one_line,
    rig,
)


@pytest.mark.parametrize(
    "sets, field",
    [
        (["metrics.convergence_window_s=1e308"], "metrics.convergence_window_s"),
        (["reference.frequency_hz=1e-308"], "reference.frequency_hz"),
    ],
)
def test_values_that_overflowed_the_metrics_are_refused_up_front(short_file, tmp_path, sets, field):
    r = rig(
        "run", str(short_file), "--rerun", "off", "--out", str(tmp_path / "r"), *[x for s in sets for x in ("--set", s)]
    )
    assert field in one_line(r, 2)
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------------------------------------------
# 10. input hygiene


def test_a_device_or_a_huge_file_is_not_read_as_a_profile(tmp_path):
    assert "not a regular file" in one_line(rig("validate", "/dev/zero"), 2)
    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * (2 << 20))
    assert "larger than 1 MB" in one_line(rig("validate", str(big)), 2)


def test_error_lines_name_a_value_without_echoing_it_whole(short_file):
    line = one_line(rig("validate", str(short_file), "--set", "name=" + "a" * 100_000), 2)
    assert "name" in line and len(line) < 400


@pytest.mark.parametrize("value", ["true", '"1.5"', "1:20", "0x28", "010", "1_0"])
def test_loose_coercions_are_refused(short_file, value):
    assert "duration_s" in one_line(rig("validate", str(short_file), "--set", f"duration_s={value}"), 2)


def test_an_empty_controller_name_and_ignored_gains_are_refused(short_file, tmp_path):
    out = tmp_path / "r"
    assert "--controller: an empty name" in one_line(rig("run", short_file, "--controller", "", "--out", out), 2)
    r = rig("run", short_file, "--set", "controller.params.arc.k2=500", "--out", out)
    assert "this run uses controller baseline, so these parameters would be ignored" in one_line(r, 2)
    assert not out.exists()


def test_a_shortened_run_is_told_the_set_that_fixes_its_window_and_that_set_does(tmp_path):
    # issue 31: rig run paper/sine_025hz --set duration_s=3 was refused with no hint (its window is 12 s)
    line = one_line(rig("validate", "paper/sine_025hz", "--set", "duration_s=3"), 2)
    fix = line.split("e.g. ", 1)[1].split()[:2]
    assert fix == ["--set", "metrics.window_s=1.5"], line
    assert rig("validate", "paper/sine_025hz", "--set", "duration_s=3", *fix).returncode == 0
