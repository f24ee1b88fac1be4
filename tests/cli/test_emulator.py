"""rig daq-emulator (rig/cli/emulator.py): its arguments checked, a bus it cannot open named in one line."""

from __future__ import annotations

import pytest
from helpers import (
    one_line,
    rig,
)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--payload-kg", "-5"], "payload_kg"),
        (["--duration-s", "nan"], "--duration-s"),
        (["--duration-s", "-1"], "--duration-s"),
        (["--seed", "-1"], "--seed"),
        (["--x0-m", "nan"], "x0_m"),
        (["--x0-m", "5"], "x0_m"),
    ],
)
def test_daq_emulator_arguments_are_checked(args, words):
    assert words in one_line(rig("daq-emulator", "-i", "virtual", "-c", "x", *args), 2)


def test_a_bus_the_emulator_cannot_open_is_one_line_naming_it():
    # no such interface on any machine (and no AF_CAN at all on some): a backend failure, exit 3, never a traceback;
    # with AF_CAN, python-can logs why itself: that goes into the one line, not before it
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-nosuchcan0", "--duration-s", "1")
    assert "socketcan/rig-nosuchcan0: cannot open the bus" in one_line(r, 3)
    assert "internal error" not in r.stderr
    # a name the kernel cannot hold (16 characters; Linux's limit is 15) is bad input, before anything opens
    r = rig("daq-emulator", "-i", "socketcan", "-c", "rig-no-such-can0", "--duration-s", "1")
    assert "16 characters; a Linux interface name has at most 15" in one_line(r, 2)
