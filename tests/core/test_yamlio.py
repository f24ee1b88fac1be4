"""Strict YAML reading (rig/core/yamlio.py): a duplicate key is an error naming both lines, YAML 1.1's surprising
numbers stay strings, every problem is one ProfileError naming the file and the line, and a path written in a file
points where the file says."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
import yaml

from rig.core.errors import ProfileError
from rig.core.yamlio import MAX_YAML_BYTES, load_yaml_file, load_yaml_text, path_in_file, short_repr


def test_a_duplicate_key_is_an_error_naming_both_lines():
    with pytest.raises(ProfileError) as e:
        load_yaml_text("name: a\nduration_s: 3\nname: b\n", "p.yaml")
    assert str(e.value) == "p.yaml: line 3, column 1: malformed YAML: duplicate key 'name' (first at line 1)"
    # the same key in two different mappings is no duplicate
    assert load_yaml_text("a: {x: 1}\nb: {x: 2}\n", "p.yaml") == {"a": {"x": 1}, "b": {"x": 2}}


def test_yaml_11s_surprising_numbers_stay_strings_and_plain_numbers_are_numbers():
    data = load_yaml_text(
        "sexagesimal: 1:20\nhex: 0x28\noctal: 010\nunderscored: 1_000\n"
        "small: 1e-4\nbig: 2E+3\nneg: -7\nplus: +3\nzero: 0\nfrac: .5\ninf: -.inf\nnan: .NaN\nflag: true\n",
        "p.yaml",
    )
    assert {k: data[k] for k in ("sexagesimal", "hex", "octal", "underscored")} == {
        "sexagesimal": "1:20", "hex": "0x28", "octal": "010", "underscored": "1_000"
    }  # fmt: skip
    assert (data["small"], data["big"], data["neg"], data["plus"], data["zero"], data["frac"]) == (
        1e-4, 2000.0, -7, 3, 0, 0.5
    )  # fmt: skip
    assert type(data["neg"]) is int and type(data["small"]) is float
    assert data["inf"] == -math.inf and math.isnan(data["nan"]) and data["flag"] is True


@pytest.mark.parametrize(
    "text, messages",
    [
        # libyaml's words (PyYAML's wheels have it), then the pure-Python parser's
        ("a: [1, 2\n", ("p.yaml: line 2, column 1: malformed YAML: did not find expected ',' or ']'",
                        "p.yaml: line 2, column 1: malformed YAML: expected ',' or ']', but got '<stream end>'")),
        ("a: b: c\n", ("p.yaml: line 1, column 5: malformed YAML: mapping values are not allowed in this context",
                       "p.yaml: line 1, column 5: malformed YAML: mapping values are not allowed here")),
        ("[" * 5000, ("p.yaml: line 1, column 1001: malformed YAML: exceeded maximum nesting depth",
                      "p.yaml: malformed YAML: nested too deeply")),
    ],
)  # fmt: skip
def test_malformed_yaml_is_one_error_naming_the_file_and_the_line(text, messages):
    with pytest.raises(ProfileError) as e:
        load_yaml_text(text, "p.yaml")
    assert str(e.value) == messages[0 if yaml.__with_libyaml__ else 1]


def test_an_unhashable_key_is_an_error_not_a_crash():
    with pytest.raises(ProfileError, match=r"^p\.yaml: line 1, column 3: malformed YAML: unhashable key "):
        load_yaml_text("? [1, 2]\n: x\n", "p.yaml")


def test_an_unhashable_key_is_named_as_written():
    with pytest.raises(ProfileError, match=r"unhashable key \[1, 2\]"):
        load_yaml_text("? [1, 2]\n: x\n", "p.yaml")


def test_a_file_is_read_as_utf8_yaml(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("name: Müller\nduration_s: 3\n", encoding="utf-8")
    assert load_yaml_file(p) == {"name": "Müller", "duration_s": 3}


def test_a_file_that_is_not_one_is_named_with_what_it_is(tmp_path):
    with pytest.raises(ProfileError, match=rf"^{tmp_path}: is a directory, expected a YAML file$"):
        load_yaml_file(tmp_path)
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # opening it would block: refused before
    with pytest.raises(ProfileError, match=r"pipe\.yaml: not a regular file, expected a YAML file$"):
        load_yaml_file(fifo)


def test_a_missing_file_suggests_the_one_beside_it(tmp_path):
    (tmp_path / "sine_025hz.yaml").write_text("a: 1\n")
    with pytest.raises(ProfileError) as e:
        load_yaml_file(tmp_path / "sine_025h.yaml")
    assert (
        str(e.value) == f"{tmp_path / 'sine_025h.yaml'}: no such file; did you mean '{tmp_path / 'sine_025hz.yaml'}'?"
    )


def test_a_file_too_large_or_not_text_is_refused_naming_why(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAX_YAML_BYTES + 1))
    with pytest.raises(ProfileError, match=r"big\.yaml: larger than 1 MB, not a profile, suite or station file$"):
        load_yaml_file(big)
    just = tmp_path / "just.yaml"
    just.write_bytes(b"#" * MAX_YAML_BYTES)  # a comment of exactly the limit is read
    assert load_yaml_file(just) is None
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("name: M\u00fcller\n".encode("latin-1"))
    with pytest.raises(ProfileError, match=r"latin1\.yaml: not UTF-8 text \(byte 7\)$"):
        load_yaml_file(latin1)


def test_a_path_in_a_file_is_relative_to_the_file_and_home_is_expanded(monkeypatch):
    monkeypatch.setenv("HOME", "/home/tester")
    assert path_in_file(Path("/suites"), "cases/step.yaml") == Path("/suites/cases/step.yaml")
    assert path_in_file(Path("/suites"), "/abs/step.yaml") == Path("/abs/step.yaml")
    assert path_in_file(Path("/suites"), "~/step.yaml") == Path("/home/tester/step.yaml")
    assert path_in_file(None, "step.yaml") == Path("step.yaml")  # the working directory


def test_a_long_value_is_cut_with_its_length():
    assert short_repr("abc") == "'abc'"
    cut = short_repr("x" * 100)
    assert cut == "'" + "x" * 47 + "… (102 chars)" and len(cut) <= 60 + 2
    assert short_repr([0, 1, 2], limit=5) == "[0… (9 chars)"
