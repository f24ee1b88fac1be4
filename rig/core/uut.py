"""Who and what a run is on record for: the unit under test's serial (``--dut``, or a station file's ``dut:``), the
operator who ran it (``--operator``) and the station (bench) it ran on (the station file's ``name``). They go into
``record.json`` (``uut``), a suite's summaries, ``campaign.parquet``, the JUnit properties, ``rig show`` and
``rig report``, as OpenHTF records a DUT id and a station id and TestStand a UUT serial and an operator.

The text rule is one for the command line and the station file: a CI server, a SQL query on ``campaign.parquet``
and a JUnit reader compare these strings byte for byte, so a value is refused rather than cleaned up.
"""

from __future__ import annotations

from typing import Any

from rig.core.errors import InputError
from rig.core.yamlio import short_repr

#: the longest DUT serial, operator name or station id a record takes (characters)
UUT_TEXT_MAX_CHARS = 64
#: the record's ``uut`` keys, in the order every report shows them
UUT_KEYS = ("dut", "operator", "station")
#: what a value must be, in the words of every error line
UUT_TEXT_EXPECTED = (
    f"a non-empty printable string of at most {UUT_TEXT_MAX_CHARS} characters, no control characters and no "
    "leading or trailing space"
)


def uut_text_problem(value: Any) -> str | None:
    """What is wrong with ``value`` as a DUT serial or an operator name (``expected …, got …``), None if nothing."""
    ok = (
        isinstance(value, str)
        and 0 < len(value) <= UUT_TEXT_MAX_CHARS
        and value.isprintable()  # no control characters, no line or paragraph separators
        and value == value.strip()  # 'SN1 ' would not match 'SN1' in a query
    )
    if ok:
        return None
    got = short_repr(value) if isinstance(value, str) else type(value).__name__
    if isinstance(value, str) and len(value) > UUT_TEXT_MAX_CHARS:
        got = f"{len(value)} characters"
    return f"expected {UUT_TEXT_EXPECTED}, got {got}"


def check_uut_text(value: Any, where: str) -> str:
    """``value`` if it is a valid DUT serial or operator name; raises :class:`InputError` (one line naming
    ``where``, the option or field) otherwise."""
    problem = uut_text_problem(value)
    if problem is not None:
        raise InputError(f"{where}: {problem}")
    return value


def uut_section(dut: str | None = None, operator: str | None = None, station: str | None = None) -> dict[str, Any]:
    """The record's ``uut`` section: every key present, None where nothing named it."""
    return {"dut": dut, "operator": operator, "station": station}


def uut_of(data: Any) -> dict[str, Any] | None:
    """The ``uut`` of a record or a summary (a dict with the three keys, values as text or None), or None when it
    has none (written before the section existed) or it is not a JSON object."""
    section = data.get("uut") if isinstance(data, dict) else None
    if not isinstance(section, dict):
        return None
    return {k: (None if section.get(k) is None else str(section.get(k))) for k in UUT_KEYS}


def uut_words(uut: dict[str, Any] | None) -> str:
    """``DUT SN-1 · operator alice · station bench-2`` (``not given``, or ``none`` for the station, where None);
    ``not recorded`` for a record or summary written before the section existed."""
    if uut is None:
        return "not recorded (written before the rig recorded it)"
    return " · ".join(f"{'DUT' if k == 'dut' else k} {uut.get(k) or _NONE[k]}" for k in UUT_KEYS)


#: what a report says for a key nothing named
_NONE = {"dut": "not given", "operator": "not given", "station": "none (no station file)"}


def daq_words(record: Any) -> str | None:
    """The DAQ's identity as the device gave it (a CANopen node's 0x1018 and 0x1008; a DBC-mapped device's DBC), from
    a record's ``backend.daq_identity``; None when the record has none (the sim, the rig's own protocol)."""
    backend = record.get("backend") if isinstance(record, dict) else None
    daq = backend.get("daq_identity") if isinstance(backend, dict) else None
    if not isinstance(daq, dict):
        return None
    head = " ".join(str(daq[k]) for k in ("protocol",) if daq.get(k))
    node = f" node {daq['node_id']}" if daq.get("node_id") is not None else ""
    name = f": {daq['name']}" if daq.get("name") else ""
    rest = ", ".join(f"{k.replace('_id', '').replace('_', ' ')} {daq[k]}" for k in
                     ("vendor_id", "product_code", "revision", "serial") if daq.get(k))  # fmt: skip
    return f"{head}{node}{name}" + (f" ({rest})" if rest else "")
