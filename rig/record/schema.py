"""The run record (``record.json``) as a typed model, the outcomes a run ends with, and the exit statuses they map to.

:class:`RunRecord` is what the supervisor builds and writes and what ``rig show``, ``plot``, ``compare``, ``export``
and ``recover`` read (:func:`rig.record.read.open_run`). The sections every reader relies on are typed; a backend's
or a writer's own sections (``replay``, a plugin's) are kept as they are, as extra fields. The JSON on disk is the
one rig wrote before this model existed, key for key: :meth:`RunRecord.to_json_dict` gives it, in the order the
supervisor fills it in (the head of the record, then the backend's sections, then what the end of the run adds).

Outcomes are :class:`Outcome` members, a ``StrEnum``: ``Outcome.PASS == "PASS"``, and JSON, Arrow and f-strings see
the plain text.
"""

from __future__ import annotations

import signal
from collections.abc import Iterable, Mapping
from enum import Enum, StrEnum
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, PlainValidator, StrictBool, StrictInt, StrictStr, ValidationError
from pydantic_core import PydanticCustomError

from rig.core.errors import Aborted, InputError


class Outcome(StrEnum):
    """How a run ended. ``RUNNING`` is the record written before the loop starts: left like that, the process
    died (``rig recover`` completes it as ``ABORTED``)."""

    RUNNING = "RUNNING"
    PASS = "PASS"
    FAIL = "FAIL"
    ERROR = "ERROR"
    ABORTED = "ABORTED"


class Verdict(StrEnum):
    """A criterion's (a measurement's) result: within its limits, beyond them, or no value to judge."""

    PASS = "PASS"
    FAIL = "FAIL"
    UNSET = "UNSET"


#: the outcomes of a run that ran to its end: its criteria decided
FINISHED = (Outcome.PASS, Outcome.FAIL)
#: the outcomes a run ends with (every one but RUNNING)
ENDED = (Outcome.PASS, Outcome.FAIL, Outcome.ERROR, Outcome.ABORTED)


class EndedBy(StrEnum):
    """What ended a run (``record.json`` → ``ended_by``): whose verdict its outcome is."""

    #: the loop ran to its end and the criteria decided: PASS or FAIL, a verdict on the unit under test
    CRITERIA = "criteria"
    #: the unit under test drove the rig into an interlock (position, pressure) or gave a non-finite command: FAIL
    INTERLOCK = "interlock"
    #: the bench failed: the backend, the bus, the DAQ, a sensor, the machine's timing (a loop overrun), the disk,
    #: or the rig was not in a state to start (an interlock before the first command): ERROR
    BENCH = "bench"
    #: a bug in the rig or in a plugin (an exception that is not one of the rig's own errors): ERROR
    RIG = "rig"
    #: Ctrl-C or SIGTERM stopped it: ABORTED (``outcome_reason`` names the signal)
    SIGINT = "SIGINT"
    SIGTERM = "SIGTERM"
    #: its process died (kill -9, a crash, a power cut); ``rig recover`` completed the record: ABORTED
    KILLED = "killed"


def ran_to_end(outcome: str, ended_by: str | None = None) -> bool:
    """Whether a run ran to its end and its criteria decided (PASS, or FAIL by a criterion): not a FAIL by an
    interlock (the run stopped early: its metrics are missing), an ERROR or an ABORTED run. ``ended_by`` is
    missing from records and rows written before issue 19 (an interlock was then an ERROR)."""
    return outcome in FINISHED and ended_by != EndedBy.INTERLOCK


#: The exit status of every command, in one table — the code's (here) and the README's ("Exit status"); a change of
#: the contract is a change here only. Three things are kept apart: the verdict on the unit under test, a failure of
#: the tool or the bench, and an interrupt.
#:
#: * 0 (PASS): every criterion passed; a command that is not a run did what it was asked;
#: * 1 (FAIL): the unit under test failed — a criterion, or the controller drove the rig into an interlock or gave
#:   a non-finite command (``ended_by`` says which); ``rig replay``: commands differ from the recorded ones;
#:   ``rig compare``: a regression; ``rig check``: a check failed;
#: * 2 (:data:`EXIT_BAD_INPUT`): bad input — a profile, a suite or campaign file, an argument, an address, a damaged
#:   record — one line on stderr, before anything is written (``rig report`` still writes the page of a run whose
#:   ``signals.parquet`` is damaged, saying so on it: the rest of the record is worth reading);
#: * 3 (ERROR): the tool or the bench failed — the backend, the bus, the DAQ, the disk, a loop overrun, a bug in
#:   the rig (``rig: internal error``) — one line, and a complete record once a run directory exists;
#: * 128 + N: stopped by signal N, as a shell reports it: **130** Ctrl-C (SIGINT), **143** SIGTERM
#:   (:func:`signal_exit_status`); the run's record ends ABORTED. A signal that arrives while the record of a run
#:   that had finished is written is held until the record is complete: the record keeps its outcome (PASS stays
#:   PASS), and the command still exits 130 or 143, so that a script or a CI job sees that it was stopped.
#:
#: Many runs (suite, study, campaign, tune: :func:`aggregate_exit_status`): the batch's own signal if one stopped
#: it, else the worst of its runs' statuses (a run ABORTED while the batch went on counts as an ERROR of the
#: tool), 0 for none; a batch that stopped early without a signal (a worker process died) is at least 3.
EXIT_STATUS: Mapping[Outcome, int] = {
    Outcome.PASS: 0,
    Outcome.FAIL: 1,
    Outcome.ERROR: 3,
    Outcome.ABORTED: 128 + signal.SIGINT,
    Outcome.RUNNING: 3,
}
#: bad input: one line on stderr naming the file and field (``InputError``)
EXIT_BAD_INPUT = 2
#: the stop signals and the exit status each gives (128 + its number, as shells report a process it ended)
SIGNAL_EXIT_STATUS: Mapping[str, int] = {"SIGINT": 128 + signal.SIGINT, "SIGTERM": 128 + signal.SIGTERM}


def signal_exit_status(name: str | None) -> int:
    """The exit status of a command stopped by signal ``name`` (``SIGTERM`` → 143); Ctrl-C's (130) when unknown."""
    return SIGNAL_EXIT_STATUS.get(name or "SIGINT", SIGNAL_EXIT_STATUS["SIGINT"])


def exit_status(outcome: str, ended_by: str | None = None) -> int:
    """The exit status of one run that ended ``outcome`` (:data:`EXIT_STATUS`): ABORTED by its signal
    (``ended_by``: 130 or 143; a run whose process died: ERROR's); a text no run ends with: ERROR's."""
    try:
        o = Outcome(outcome)
    except ValueError:
        return EXIT_STATUS[Outcome.ERROR]
    if o is Outcome.ABORTED:
        return EXIT_STATUS[Outcome.ERROR] if ended_by == EndedBy.KILLED else signal_exit_status(ended_by)
    return EXIT_STATUS[o]


def aggregate_exit_status(outcomes: Iterable[str], interrupted: bool = False, signal_name: str | None = None) -> int:
    """The exit status of many runs: the signal's that stopped the batch (``signal_name``); else the worst of the
    runs' (0 for none), an ABORTED run counting as an ERROR of the tool (the batch went on); a batch stopped early
    for a reason of its own (``interrupted`` without a signal: a worker died) is at least ERROR's."""
    if signal_name is not None:
        return signal_exit_status(signal_name)
    worst = max(
        (EXIT_STATUS[Outcome.ERROR] if o == Outcome.ABORTED else exit_status(o) for o in outcomes),
        default=EXIT_STATUS[Outcome.PASS],
    )
    return max(worst, EXIT_STATUS[Outcome.ERROR]) if interrupted else worst


def counts_exit_status(counts: Mapping[str, int], interrupted: bool = False, signal_name: str | None = None) -> int:
    """:func:`aggregate_exit_status` of a summary's outcome counts (``{"PASS": 3, "FAIL": 1, ...}``)."""
    return aggregate_exit_status((o for o, n in counts.items() if n), interrupted, signal_name)


def error_exit_status(error: BaseException, signal_name: str | None = None) -> int:
    """The exit status of a command that raised ``error``: bad input; else, for Ctrl-C or SIGTERM, the status of
    ``signal_name`` (the signal the process received; Ctrl-C's when unknown); else ERROR's."""
    if isinstance(error, InputError):
        return EXIT_BAD_INPUT
    if isinstance(error, (KeyboardInterrupt, Aborted)):
        return signal_exit_status(getattr(error, "signal", None) or signal_name)
    return EXIT_STATUS[Outcome.ERROR]


# -- the model -------------------------------------------------------------------------------------------------------


def _json_number(v: Any) -> Any:
    # int stays int and float stays float: a record read and written again keeps its exact text
    if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)):
        return v
    raise PydanticCustomError("json_number", "a number or null")


#: a JSON number (not a bool) or null, kept as it was read
Number = Annotated[Any, PlainValidator(_json_number)]


#: the loop section's words (every other value is a figure): which loop ran, why not the compiled one, how work was
#: timed
LOOP_TEXT_KEYS = ("engine", "engine_why", "work_timing")


def _loop_section(v: Any) -> Any:
    if not isinstance(v, dict):
        raise PydanticCustomError("dict_type", "an object")
    for k, x in v.items():
        if k in LOOP_TEXT_KEYS:
            if not (x is None or isinstance(x, str)):
                raise PydanticCustomError("json_text", "a string or null", {"key": str(k)})
            continue
        try:
            _json_number(x)
        except PydanticCustomError:
            # named with its key: a damaged record's one line says which figure (loop.wall_s)
            raise PydanticCustomError("json_number", "a number or null", {"key": str(k)}) from None
    return v


#: the loop section: figures (:data:`Number`), and the words of :data:`LOOP_TEXT_KEYS`
LoopSection = Annotated[dict[str, Any], PlainValidator(_loop_section)]


JsonObject = dict[str, Any]


class _Section(BaseModel):
    model_config = ConfigDict(extra="allow")

    def to_json_dict(self) -> dict[str, Any]:
        """The fields that were set (read or assigned), then the extra ones, as plain JSON values."""
        out = {k: _plain(getattr(self, k)) for k in type(self).model_fields if k in self.model_fields_set}
        out.update({k: _plain(v) for k, v in (self.__pydantic_extra__ or {}).items()})
        return out


class Measurement(_Section):
    """One criterion of the profile (or a backend's own gate, with ``detail``): its value, limits and verdict."""

    name: StrictStr | None = None
    value: Number = None
    min: Number = None
    max: Number = None
    outcome: Verdict | None = None
    detail: StrictStr | None = None


class Event(_Section):
    """A supervisor event: a state change, a trip, a fault; ``t_s`` is the run's time (s), None before the loop."""

    t_s: Number = None
    state: StrictStr = ""
    message: StrictStr = ""


#: the sections at the head of a record, in the order the supervisor writes them (then a backend's own sections)
_HEAD = (
    "outcome",
    "outcome_reason",
    "ended_by",
    "profile",
    "controller",
    "backend",
    "seed",
    "uut",
    "started_utc",
    "ended_utc",
    "realtime",
    "versions",
    "host",
    "process",
    "journal",
    "telemetry_notes",
    "realtime_settings",
    "platform",
    "recovered",
)
#: the sections the end of the run adds, after the backend's
_TAIL = (
    "safe_stop", "error", "metrics", "measurements", "loop", "timing", "finish_errors", "telemetry", "events",
    "artifacts",
)  # fmt: skip


class RunRecord(_Section):
    """``record.json``: what was asked for (profile, controller, backend, seed), how the run ended (outcome and
    reason), what it measured (metrics, criteria, loop timing), what happened (events) and the files it wrote.

    Every field but ``outcome`` may be missing from a record (an early or a recovered one); extra sections are kept.
    """

    outcome: Outcome
    outcome_reason: StrictStr = ""
    #: what ended the run (:class:`EndedBy`); records written before issue 19 lack it
    ended_by: EndedBy | None = None
    profile: JsonObject = Field(default_factory=dict)  # name, source, sha256, overrides, loaded (the resolved profile)
    controller: JsonObject = Field(default_factory=dict)  # name, params, and warm_start {from, theta}
    backend: JsonObject = Field(default_factory=dict)  # name, and the backend's parameters and counters
    seed: StrictInt | None = None
    #: the unit under test's serial, the operator and the station (rig.core.uut); records written before it lack it
    uut: JsonObject | None = None
    started_utc: StrictStr | None = None
    ended_utc: StrictStr | None = None
    realtime: StrictBool = False
    versions: JsonObject = Field(default_factory=dict)
    host: JsonObject = Field(default_factory=dict)
    process: JsonObject = Field(default_factory=dict)  # node, pid, start_ticks: who ran it (rig recover)
    journal: JsonObject | None = None
    telemetry_notes: list[Any] | None = None
    realtime_settings: JsonObject | None = None
    #: a real-time run's machine: kernel and preemption, hypervisor, isolation, the loop CPU's IRQs, limits
    #: (rig.core.host.static_facts; the latency probe is rig doctor's, never a run's)
    platform: JsonObject | None = None
    recovered: JsonObject | None = None
    safe_stop: JsonObject | None = None  # command_v, sent, after_tick, device_applies_v
    error: JsonObject | None = None  # type, message, traceback of an error that was not a trip or an abort
    metrics: dict[str, Number] = Field(default_factory=dict)  # tracking metrics (units in the names)
    measurements: list[Measurement] = Field(default_factory=list)
    #: ticks, timing (µs), wall_s, cpu_s; engine (python or compiled), engine_why, work_timing
    loop: LoopSection = Field(default_factory=dict)
    #: a real-time run's timing verdict: budget, within_budget, over_budget (words), late_histogram (edges_us, counts)
    timing: JsonObject | None = None
    finish_errors: list[JsonObject] | None = None
    telemetry: JsonObject | None = None
    events: list[Event] = Field(default_factory=list)
    artifacts: list[StrictStr] = Field(default_factory=list)

    # -- reading -----------------------------------------------------------------------------------------------------
    @classmethod
    def from_json_dict(cls, data: dict[str, Any], path: Path | str) -> RunRecord:
        """The record read from ``path`` (a parsed JSON object); raises InputError, one line naming the first field
        that is not what this rig writes."""
        # a section written as null is read as missing (the rig never writes one so; old hand-edited records may)
        data = {k: v for k, v in data.items() if v is not None or k not in _EMPTY_WHEN_NULL}
        for key in _OBJECT_EXTRAS:  # a backend's section that every reader of a record relies on
            if data.get(key) is not None and not isinstance(data[key], dict):
                raise InputError(_one_line(path, {"loc": (key,), "input": data[key], "type": "dict_type"}))
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            raise InputError(_one_line(path, e.errors()[0])) from None

    @property
    def profile_name(self) -> str:
        return str(self.profile.get("name", "?"))

    @property
    def controller_name(self) -> str:
        return str(self.controller.get("name", "?"))

    @property
    def backend_name(self) -> str:
        return str(self.backend.get("name", "?"))

    @property
    def loaded_profile(self) -> dict[str, Any]:
        """The resolved profile the run used ({} when the record does not hold it)."""
        loaded = self.profile.get("loaded")
        return loaded if isinstance(loaded, dict) else {}

    # -- writing -----------------------------------------------------------------------------------------------------
    def add_sections(self, sections: Mapping[str, Any]) -> None:
        """Add (or replace) top-level sections: a backend's own (``replay``), kept after the head of the record."""
        for key, value in sections.items():
            if key in type(self).model_fields:
                setattr(self, key, value)
            else:
                assert self.__pydantic_extra__ is not None
                self.__pydantic_extra__[str(key)] = value

    def section(self, key: str) -> Any:
        """A top-level section by name, typed or extra (None if the record has none)."""
        if key in type(self).model_fields:
            return getattr(self, key) if key in self.model_fields_set else None
        return (self.__pydantic_extra__ or {}).get(key)

    def to_json_dict(self) -> dict[str, Any]:
        """The record as ``record.json`` holds it: the head, a backend's sections, then the end of the run."""
        fields_set = self.model_fields_set
        out = {k: _plain(getattr(self, k)) for k in _HEAD if k in fields_set}
        out.update({k: _plain(v) for k, v in (self.__pydantic_extra__ or {}).items()})
        out.update({k: _plain(getattr(self, k)) for k in _TAIL if k in fields_set})
        return out


assert set(_HEAD) | set(_TAIL) == set(RunRecord.model_fields), "every section has its place in record.json"

#: extra sections that readers rely on being JSON objects (the replay's comparison)
_OBJECT_EXTRAS = ("replay",)
#: sections that a null reads as missing
_EMPTY_WHEN_NULL = ("profile", "controller", "backend", "versions", "host", "process", "metrics", "measurements",
                    "loop", "events", "artifacts", "outcome_reason", "realtime")  # fmt: skip


def _plain(v: Any) -> Any:
    """A value of the model as JSON holds it: sections as dicts, enum members as their text."""
    if isinstance(v, _Section):
        return v.to_json_dict()
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, Enum):
        return v.value
    return v


#: what a reader is told was expected, by pydantic's error type (the words rig has always used)
_EXPECTED = {
    "dict_type": "a JSON dict",
    "model_type": "a JSON dict",
    "model_attributes_type": "a JSON dict",
    "list_type": "a JSON list",
    "string_type": "a JSON str",
    "int_type": "a JSON int",
    "bool_type": "a JSON bool",
}


def _one_line(path: Path | str, err: Any) -> str:
    loc = err["loc"]
    field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
    got = err["input"]
    kind = err["type"]
    if kind in ("json_number", "json_text") and "key" in (err.get("ctx") or {}):  # inside a section: loop.wall_s
        field = f"{field}.{err['ctx']['key']}"
        got = got[err["ctx"]["key"]]
        if kind == "json_text":
            return f"{path}: {field}: expected a string or null, got {type(got).__name__} (a damaged record?)"
    if kind == "json_number":
        expected = "a number or null"
    elif kind in ("dict_type", "model_type", "model_attributes_type") and len(loc) > 1:
        expected = "an object"
    elif kind == "enum":
        if isinstance(got, str):
            return f"{path}: {field}: expected one of {err['ctx']['expected']}, got {got!r} (a damaged record?)"
        expected = "a JSON str"
    else:
        expected = _EXPECTED.get(kind, str(err.get("msg", kind)).lower())
    return f"{path}: {field}: expected {expected}, got {type(got).__name__} (a damaged record?)"
