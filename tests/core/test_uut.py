"""The unit under test's words (rig/core/uut.py): what a DUT serial or an operator name may be, the one line that
refuses the rest, and how a record or a summary from before the section reads."""

from __future__ import annotations

import pytest

from rig.core.errors import InputError
from rig.core.uut import UUT_TEXT_MAX_CHARS, check_uut_text, uut_of, uut_section, uut_text_problem, uut_words


@pytest.mark.parametrize("value", ["SN-0042", "0042", "Zoë Müller", "a", "x" * UUT_TEXT_MAX_CHARS, "CYL 7/B #3"])
def test_a_printable_name_of_at_most_64_characters_is_taken_as_it_is(value):
    assert uut_text_problem(value) is None and check_uut_text(value, "--dut") == value


@pytest.mark.parametrize(
    "value, got",
    [
        ("", "got ''"),
        ("   ", "got '   '"),
        (" SN1", "got ' SN1'"),
        ("SN1 ", "got 'SN1 '"),
        ("SN\x01", "got 'SN\\x01'"),
        ("SN\n1", "got 'SN\\n1'"),
        ("SN\t1", "got 'SN\\t1'"),
        ("SN\u2028", "got 'SN\\u2028'"),  # a line separator: a report would break the line there
        ("x" * (UUT_TEXT_MAX_CHARS + 1), f"got {UUT_TEXT_MAX_CHARS + 1} characters"),
        (42, "got int"),
        (None, "got NoneType"),
    ],
)
def test_anything_else_is_one_line_naming_where_and_what_was_expected(value, got):
    with pytest.raises(InputError) as e:
        check_uut_text(value, "--operator")
    line = str(e.value)
    assert line.startswith("--operator: expected a non-empty printable string of at most 64 characters, no control ")
    assert line.endswith(got) and "\n" not in line


def test_the_section_has_every_key_and_its_words_say_what_was_not_given():
    assert uut_section() == {"dut": None, "operator": None, "station": None}
    assert uut_words(uut_section("SN-1", "alice", "bench-7")) == "DUT SN-1 · operator alice · station bench-7"
    assert uut_words(uut_section()) == "DUT not given · operator not given · station none (no station file)"
    assert uut_words(None) == "not recorded (written before the rig recorded it)"


def test_a_record_or_summary_without_the_section_has_none():
    assert uut_of({"seed": 1}) is None and uut_of({"uut": "SN-1"}) is None and uut_of([1]) is None
    assert uut_of({"uut": {"dut": "SN-1"}}) == {"dut": "SN-1", "operator": None, "station": None}


def test_daq_words_name_the_device_as_it_named_itself():
    from rig.core.uut import daq_words

    rec = {"backend": {"daq_identity": {"protocol": "CANopen CiA 301/401", "node_id": 5, "name": "IO-4",
                                        "vendor_id": "0x00000001", "serial": "0x00000401"}}}  # fmt: skip
    assert daq_words(rec) == "CANopen CiA 301/401 node 5: IO-4 (vendor 0x00000001, serial 0x00000401)"
    assert daq_words({"backend": {"name": "sim"}}) is None and daq_words({}) is None and daq_words(None) is None
