"""The names and texts every command shares: a name as part of a file name (one rule: Unicode, spaces, ``..``,
empty names), the default output directory, a value as ``--set`` text that reads back as the same value, and a
number in a report."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.core.formats import MISSING, fmt_number, set_text
from rig.core.naming import EMPTY_NAME, MAX_NAME_CHARS, safe_name, stamped_dir
from rig.profile.overrides import parse_override


@pytest.mark.parametrize(
    "name, expect",
    [
        ("arnnc_plus", "arnnc_plus"),
        ("rig_examples.sf:StateFeedback", "rig_examples_sf_StateFeedback"),  # a plugin's module path
        ("plant.params.fc_ext_n", "plant_params_fc_ext_n"),
        ("my run 1", "my_run_1"),
        ("a  /  b", "a_b"),  # one _ for a run of them
        ("Müller", "M_ller"),
        ("θ̂1 gain", "1_gain"),
        ("日本", EMPTY_NAME),
        ("..", EMPTY_NAME),
        (".hidden", "hidden"),
        ("../../etc/passwd", "etc_passwd"),
        ("", EMPTY_NAME),
        ("   ", EMPTY_NAME),
        ("-rf", "rf"),
        ("a-b", "a-b"),
        ("x" * 300, "x" * MAX_NAME_CHARS),
    ],
)
def test_a_name_in_a_file_name_follows_one_rule(name, expect):
    assert safe_name(name) == expect


@given(st.text())
def test_any_name_gives_one_harmless_path_component(name):
    s = safe_name(name)
    assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]*", s) and len(s) <= MAX_NAME_CHARS
    assert s not in (".", "..") and Path(s).name == s and safe_name(s) == s


@pytest.mark.system
def test_a_default_output_directory_is_stamped_under_logs():
    d = stamped_dir("campaign", "my sweep")
    assert d.parent == Path("logs")
    assert re.fullmatch(r"\d{8}T\d{6}_\d{6}Z_campaign_my_sweep", d.name), d.name
    assert stamped_dir("identify", root=Path("/tmp/x")).parent == Path("/tmp/x")


def _same(a, b) -> bool:
    """Equal and of the same types all the way down (1 is not 1.0, True is not 1), nan equal to nan."""
    if type(a) is not type(b) and not (isinstance(a, (list, tuple)) and isinstance(b, list)):
        return False
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


def _read_back(value):
    return parse_override(f"controller.params.x.y={set_text(value)}")[1]


SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text()
VALUES = st.recursive(
    SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(), inner, max_size=3)
)


@given(VALUES)
def test_set_text_reads_back_as_the_same_value(value):
    assert _same(_read_back(value), value), set_text(value)


@given(st.floats(allow_nan=False) | st.integers(-(10**6), 10**6).map(str) | st.sampled_from(["1e-05", ".5", "+1"]))
def test_numbers_and_text_that_looks_like_a_number_keep_their_type(value):
    back = _read_back(value)
    assert type(back) is type(value) and back == value


@pytest.mark.parametrize(
    "value, text",
    [
        (True, "true"),
        (None, "null"),
        (30, "30"),
        (30.0, "30.0"),
        (1e-05, "1.0e-05"),  # a float to a YAML 1.1 reader as well
        (0.0123456789012, "0.0123456789012"),  # every digit: a campaign point's record reproduces its run
        (float("inf"), ".inf"),
        ("element", "element"),
        ("theta1min", "theta1min"),
        ("yes", '"yes"'),
        ("1.0", '"1.0"'),
        ("a b", '"a b"'),
        ("", '""'),
        ([0.41, -10.5, "norm"], "[0.41, -10.5, norm]"),
        ({"kind": "sinusoid", "frequency_hz": 0.5}, "{kind: sinusoid, frequency_hz: 0.5}"),
    ],
)
def test_set_text_is_plain_where_it_can_be(value, text):
    assert set_text(value) == text


def test_set_text_of_a_numpy_scalar_is_its_value():
    import numpy as np

    assert set_text(np.float64(0.25)) == "0.25" and set_text(np.int64(3)) == "3" and set_text(np.bool_(True)) == "true"
    with pytest.raises(TypeError, match="no --set text for a object"):
        set_text(object())


@pytest.mark.parametrize(
    "value, kw, text",
    [
        (None, {}, MISSING),
        (1.23456, {}, "1.2346"),
        (123.456, {}, "123.5"),
        (-99.99999, {}, "-100.0000"),
        (7, {}, "7"),
        ("PASS", {}, "PASS"),
        (0.2, {"decimals": 3}, "0.200"),
        (2, {"decimals": 4}, "2.0000"),
        (None, {"decimals": 4}, MISSING),
        (68.123456, {"significant": 4}, "68.12"),
        (600000, {"significant": 4}, "600000"),
        (True, {"significant": 4}, "True"),
        (0.0, {"significant": 4, "exponent_outside": (1e-3, 1e5)}, "0"),
        (0.000123, {"significant": 4, "exponent_outside": (1e-3, 1e5)}, "1.2300e-04"),
        (43.21, {"significant": 4, "exponent_outside": (1e-3, 1e5)}, "43.21"),
    ],
)
def test_a_number_in_a_report(value, kw, text):
    assert fmt_number(value, **kw) == text


def test_every_batch_summary_counts_its_runs_in_one_form():
    from rig.core.formats import runs_line

    counts = {"PASS": 6, "FAIL": 1, "ERROR": 1}  # an outcome no run ended with counts 0
    assert runs_line(8, 40, counts) == "8/40 runs: 6 PASS, 1 FAIL, 1 ERROR, 0 ABORTED"
    assert runs_line(8, 40, counts, of=" of ") == "8 of 40 runs: 6 PASS, 1 FAIL, 1 ERROR, 0 ABORTED"
