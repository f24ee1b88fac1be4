"""JUnit XML as CI servers read it — one writer for every command that gates a CI (``rig suite``, ``rig check``,
``rig compare``, ``rig replay``).

The document is valid against the Jenkins JUnit schema (``tests/data/jenkins-junit.xsd``, checked for every command
that writes one): a ``<testsuites>`` root with the totals (``tests``, ``failures``, ``errors``, ``time``: the schema
has no ``skipped`` there), one ``<testsuite>`` with ``name``, ``tests``, ``failures``, ``errors``, ``skipped``,
``time``, ``timestamp`` (UTC, ``YYYY-MM-DDTHH:MM:SS``, without a zone as the Ant schema has it) and ``hostname``;
its ``<properties>`` (rig and library versions, the commit, and what the command adds), the ``<testcase>``
elements (``classname`` dotted, ``rig.<suite>.<profile>`` for a suite, so Jenkins groups them as packages and
classes), and ``<system-out>``/``<system-err>``. A case holds at most one of ``<skipped>`` (never judged: an
interrupt cut it off; its reason as text, the schema gives it no attribute), ``<error type="ERROR">`` (the tool or
the bench failed) and ``<failure type="FAIL">`` (a verdict on the unit under test). A case's own properties (its
record, seed, outcome, the unit under test's ``dut``, ``operator`` and ``station``, metrics) are lines ``NAME =
VALUE`` of its ``<system-out>``: the schema has no ``<properties>`` in a case; ``case_properties``
(``--junit-properties``) adds that element as well, for the tools that read it (pytest's, GitLab's), at the cost of
the schema. The suite's ``<properties>`` carry ``dut``, ``operator`` and ``station`` too, where the schema has them.
"""

from __future__ import annotations

import platform
import socket
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import cast

from rig.core.provenance import git_state, rig_version
from rig.core.uut import daq_words, uut_of
from rig.record.schema import Outcome
from rig.record.timing import timing_tail, timing_verdict_text


@dataclass
class JUnitCase:
    """One test case. ``failure``, ``error`` and ``skipped`` are messages (at most one is set; none: passed);
    ``time_s`` its duration (s); ``properties`` name → value, written as text."""

    classname: str
    name: str
    time_s: float = 0.0
    failure: str | None = None
    error: str | None = None
    skipped: str | None = None
    properties: Mapping[str, object] = field(default_factory=dict)
    system_out: str = ""


def versions() -> dict[str, str]:
    """The properties every rig JUnit file carries: rig, Python and key library versions, and the commit. The
    versions are read from the installed metadata: nothing is imported (analysis must not import numba)."""
    out = {"rig.version": rig_version(), "python.version": platform.python_version()}
    for dist in ("numpy", "numba", "python-can"):
        try:
            out[f"{dist}.version"] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    g = git_state()
    if g is not None:
        out["rig.commit"] = str(g["commit"]) + ("-dirty" if g["dirty"] else "")
    return out


def junit_timestamp(utc_iso: str | None = None) -> str:
    """``utc_iso`` (an ISO 8601 time, e.g. a record's ``started_utc``; now when None) in the Ant schema's form."""
    t = datetime.fromisoformat(utc_iso.replace("Z", "+00:00")) if utc_iso else datetime.now(UTC)
    if t.tzinfo is not None:
        t = t.astimezone(UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%S")


def _text(v: object) -> str:
    return "" if v is None else str(v)


def _properties(parent: ET.Element, props: Mapping[str, object]) -> None:
    el = ET.SubElement(parent, "properties")
    for k, v in props.items():
        ET.SubElement(el, "property", name=str(k), value=_text(v))


def junit_document(
    name: str,
    cases: Iterable[JUnitCase],
    *,
    time_s: float,
    started_utc: str | None = None,
    properties: Mapping[str, object] | None = None,
    case_properties: bool = False,
) -> ET.ElementTree:
    """The document of one test suite ``name`` (see the module); ``properties`` are added after :func:`versions`;
    ``case_properties``: each case's properties in a ``<properties>`` element of its own too (outside the schema)."""
    cases = list(cases)
    counts = {
        "tests": len(cases),
        "failures": sum(c.failure is not None for c in cases),
        "errors": sum(c.error is not None for c in cases),
        "skipped": sum(c.skipped is not None for c in cases),
    }
    totals = {k: str(v) for k, v in counts.items()}
    # one attrib dict, in the order the keywords had: ElementTree writes attributes in insertion order, and a ``**``
    # of a dict[str, str] among the keywords reads to mypy as a possible ``attrib=``
    root = ET.Element(
        "testsuites", {"name": name, "time": f"{time_s:.3f}", **{k: totals[k] for k in ("tests", "failures", "errors")}}
    )
    suite = ET.SubElement(
        root,
        "testsuite",
        {
            "name": name,
            "time": f"{time_s:.3f}",
            "timestamp": junit_timestamp(started_utc),
            "hostname": socket.gethostname(),
            "id": "0",
            **totals,
        },
    )
    _properties(suite, {**versions(), **(properties or {})})
    for c in cases:
        case = ET.SubElement(suite, "testcase", classname=c.classname, name=c.name, time=f"{c.time_s:.3f}")
        if c.properties and case_properties:
            _properties(case, c.properties)
        if c.skipped is not None:  # the schema's order: skipped, error, failure, system-out
            ET.SubElement(case, "skipped").text = c.skipped
        for tag, msg, kind in (("error", c.error, "ERROR"), ("failure", c.failure, "FAIL")):
            if msg is not None:
                el = ET.SubElement(case, tag, type=kind, message=msg.splitlines()[0] if msg else "")
                el.text = msg
        out = [c.system_out] if c.system_out else []
        out += [f"{k} = {_text(v)}" for k, v in c.properties.items()]
        if out:
            ET.SubElement(case, "system-out").text = "\n".join(out)
    ET.SubElement(suite, "system-out")
    ET.SubElement(suite, "system-err")
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit_file(path: Path | str, document: ET.ElementTree) -> Path:
    """Write ``document`` to ``path`` (its directory created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    document.write(path, encoding="utf-8", xml_declaration=True)
    return path


def uut_properties(data: Mapping[str, object]) -> dict[str, object]:
    """The properties ``dut``, ``operator`` and ``station`` of a record's or a summary's ``uut`` section (an empty
    value where none was given); none for one written before the section existed."""
    uut = uut_of(data)
    return {} if uut is None else dict(uut)


def run_cases(rec: Mapping[str, object], run_dir: Path, kind: str) -> list[JUnitCase]:
    """The cases of one run's record (``rig run --junit``, ``rig replay --junit``): one per measurement (each
    criterion, and a replay's ``replay_mismatches`` gate), classname ``rig.KIND.PROFILE``, name
    ``CONTROLLER.MEASUREMENT``, a FAIL a failure; and one case ``CONTROLLER`` for how the run ended — an error when
    the bench or the rig failed (ERROR), skipped when a signal stopped it (ABORTED), a failure when the controller
    drove the rig into an interlock, passed when the criteria decided (their cases carry the verdict)."""
    # a record's profile and controller sections are mappings (the record's schema) or absent
    profile = cast("Mapping[str, object]", rec.get("profile") or {}).get("name", "?")
    controller = str(cast("Mapping[str, object]", rec.get("controller") or {}).get("name", "?"))
    classname = f"rig.{kind}.{profile}"
    common = {"record": str(run_dir), "seed": rec.get("seed"), "outcome": rec.get("outcome"), **uut_properties(rec)}
    if daq_words(rec):
        common["daq"] = daq_words(rec)
    metrics = met if isinstance(met := rec.get("metrics"), dict) else {}
    loop = lp if isinstance(lp := rec.get("loop"), dict) else {}
    run = JUnitCase(classname, controller, properties=common | {f"metric.{k}": v for k, v in sorted(metrics.items())})
    run.properties = dict(run.properties) | {f"loop.{k}": v for k, v in sorted(loop.items()) if not isinstance(v, dict)}
    run.system_out = f"record: {run_dir}"
    run.time_s = float(loop.get("wall_s") or 0.0)  # the loop's wall time: the run's own
    outcome, reason, ended_by = rec.get("outcome"), str(rec.get("outcome_reason") or ""), rec.get("ended_by")
    if outcome == Outcome.ERROR:
        run.error = reason
    elif outcome == Outcome.ABORTED:
        run.skipped = f"interrupted: {reason}"
    elif outcome == Outcome.FAIL and ended_by != "criteria":
        run.failure = reason
    cases = [run]
    timing = rec.get("timing")
    if isinstance(timing, dict):  # a real-time run's timing budget: the bench's, an error when it was not held
        budget = bud if isinstance(bud := timing.get("budget"), dict) else {}
        case = JUnitCase(classname, f"{controller}.timing", properties={
            "late_max_us": loop.get("late_max_us"), "missed_ticks": loop.get("missed"),
            "budget.late_max_us": budget.get("late_max_us"), "budget.missed_ticks": budget.get("missed_ticks"),
            **common,
        })  # fmt: skip
        case.system_out = f"timing: {timing_verdict_text(timing)}; {timing_tail(loop)}"
        if not timing.get("within_budget", True):
            case.error = f"timing over budget: {'; '.join(timing.get('over_budget') or [])}"
        cases.append(case)
    for m in cast("Iterable[object]", rec.get("measurements") or []):  # a list in the record's schema
        if not isinstance(m, dict):
            continue
        limits = ", ".join(f"{k} {m[k]:g}" for k in ("min", "max") if isinstance(m.get(k), (int, float)))
        case = JUnitCase(classname, f"{controller}.{m.get('name')}", properties={"value": m.get("value"), **common})
        case.system_out = f"{m.get('name')} = {m.get('value')} ({limits})"
        if m.get("outcome") == Outcome.FAIL:
            case.failure = f"{m.get('name')} = {m.get('value')}, expected {limits}"
        cases.append(case)
    return cases
