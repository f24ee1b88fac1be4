"""Values as text: the ``--set`` text of a value (:func:`set_text`), a number in a report (:func:`fmt_number`) and
the names of a comma-separated option (:func:`comma_names`).

:func:`set_text` is the inverse of how ``--set KEY=TEXT`` reads its value (strict YAML, :mod:`rig.core.yamlio`):
``parse(set_text(v)) == v``, of the same type, for None, bools, ints, floats (inf and nan too), strings (those that
look like numbers, booleans or YAML syntax are quoted) and lists and mappings of them. Every override the rig writes
for a user — a campaign point in a record, a study's reading, ``rig tune``'s best gains — goes through it, so it
reproduces the value bit for bit.
"""

from __future__ import annotations

import math
import re
from typing import Any, overload

from rig.core.errors import InputError
from rig.core.yamlio import load_yaml_text

#: what a report shows for a value that is not there
MISSING = "–"

# a string written plain must be one YAML reads back as itself in a block and in a flow context, and also look
# like text to a YAML 1.1 reader: a letter, '_' or '$' first, then nothing with a meaning in YAML
_PLAIN = re.compile(r"^[A-Za-z_$][A-Za-z0-9_$./+-]*$")
# written as they are inside double quotes: what PyYAML reads (yaml.reader.Reader.NON_PRINTABLE) less the line
# breaks YAML folds (NEL, LS, PS) and the byte-order mark; every other character is escaped
_PRINTABLE = re.compile("[\x09\x20-\x7e\xa0-\u2027\u202a-\ud7ff\ue000-\ufefe\uff00-\ufffd\U00010000-\U0010ffff]")
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def set_text(value: Any) -> str:
    """``value`` as the YAML text after ``--set KEY=`` that reads back as ``value`` (same type and value).

    Raises:
        TypeError: a value with no YAML text (an object other than None, bool, int, float, str, a list, tuple or
            mapping of those; numpy scalars count as their Python values).
    """
    if hasattr(value, "item") and not isinstance(value, (list, tuple, dict, str)):  # a numpy scalar
        value = value.item()
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _float_text(value)
    if isinstance(value, str):
        return value if _PLAIN.match(value) and load_yaml_text(value, "") == value else _quoted(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(set_text(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{set_text(str(k))}: {set_text(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no --set text for a {type(value).__name__}: {value!r}")


def _float_text(v: float) -> str:
    if math.isnan(v):
        return ".nan"
    if math.isinf(v):
        return ".inf" if v > 0 else "-.inf"
    text = repr(v)  # the shortest text that reads back as the same float
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"  # YAML 1.1 reads 1e-05 as text; 1.0e-05 is a float everywhere
    return text


def _quoted(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif _PRINTABLE.match(ch):
            out.append(ch)
        elif ord(ch) < 0x10000:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(f"\\U{ord(ch):08x}")
    return '"' + "".join(out) + '"'


def fmt_number(
    value: Any,
    decimals: int | None = None,
    significant: int | None = None,
    exponent_outside: tuple[float, float] | None = None,
) -> str:
    """A number as a report shows it; :data:`MISSING` for None, ``str(value)`` for anything not a number.

    With ``decimals``: fixed point (ints too, so a column lines up). With ``significant``: that many significant
    digits (general format) for a float, an int as it is; with ``exponent_outside=(lo, hi)`` as well, scientific
    notation for a magnitude outside [lo, hi) and ``0`` for zero. With neither: a float with 4 decimals below 100
    in magnitude, with 1 above (the tables' millimetres and speed factors), an int as it is.
    """
    if value is None:
        return MISSING
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if decimals is not None:
        return f"{value:.{decimals}f}"
    if isinstance(value, int):
        return str(value)
    if significant is not None:
        if exponent_outside is not None:
            if value == 0:
                return "0"
            if not exponent_outside[0] <= abs(value) < exponent_outside[1]:
                return f"{value:.{significant}e}"
        return f"{value:.{significant}g}"
    return f"{value:.4f}" if abs(value) < 100 else f"{value:.1f}"


#: the outcomes a batch's runs end with, in the order every batch command's summary line counts them
BATCH_OUTCOMES = ("PASS", "FAIL", "ERROR", "ABORTED")


def runs_line(done: int, planned: int, counts: Any, of: str = "/") -> str:
    """The head of every batch command's summary line (suite, campaign; terminal with ``/``, Markdown with
    ``" of "``): ``8/40 runs: 6 PASS, 1 FAIL, 1 ERROR, 0 ABORTED``. ``counts`` maps an outcome to its runs."""
    return f"{done}{of}{planned} runs: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in BATCH_OUTCOMES)


def count_of(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and the noun in the number it takes: "1 run", "8 runs", "0 runs" (``plural`` where it is not noun + s)."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"


@overload
def comma_names(text: str, option: str, what: str) -> list[str]: ...
@overload
def comma_names(text: None, option: str, what: str) -> None: ...
@overload
def comma_names(text: str | None, option: str, what: str) -> list[str] | None: ...


def comma_names(text: str | None, option: str, what: str) -> list[str] | None:
    """The names of a comma-separated option (``--controllers a,b``), the blanks around each dropped; None when
    the option was not given. Raises InputError naming ``option`` and ``what`` it takes for one given with no name
    in it (``""``, ``","``): an empty list typed is a slip (an unset variable in a script), never "every one"."""
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise InputError(f"{option}: expected {what}, comma-separated, got {text!r}")
    return names
