"""A batch's progress (rig/batch/progress.py): a tqdm bar on a terminal, one plain line per finished run elsewhere
(a CI log, a file, a pipe), with no carriage return or escape code in it."""

from __future__ import annotations

import io

from tqdm import tqdm

from rig.batch import progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_off_a_terminal_each_update_is_one_plain_line_with_the_count_and_the_last_result():
    out = io.StringIO()
    bar = progress.progress_bar(total=40, desc="suite paper", unit="run", file=out)
    assert isinstance(bar, progress.LineProgress)
    bar.set_postfix_str("step × arc: PASS")
    bar.update()
    bar.set_postfix_str("step × drc: FAIL")
    bar.update(2)
    bar.close()
    assert out.getvalue() == (
        "rig: suite paper: 1/40 runs (step × arc: PASS)\nrig: suite paper: 3/40 runs (step × drc: FAIL)\n"
    )
    assert "\r" not in out.getvalue() and "\x1b" not in out.getvalue()


def test_a_line_without_a_total_or_a_result_says_only_the_count():
    out = io.StringIO()
    bar = progress.progress_bar(desc="tune", unit="trial", file=out)
    bar.update(2)
    assert out.getvalue() == "rig: tune: 2 trials\n"


def test_the_default_is_stderr_and_the_unit_defaults_to_it(capsys):
    progress.progress_bar(total=2, desc="study").update()
    assert capsys.readouterr().err == "rig: study: 1/2 its\n"


def test_a_terminal_gets_a_tqdm_bar_and_disable_gets_a_silent_one():
    term = _Terminal()
    bar = progress.progress_bar(total=3, desc="suite", file=term)
    assert isinstance(bar, tqdm)
    bar.update()
    bar.close()
    assert "\r" in term.getvalue() and "1/3" in term.getvalue()
    quiet = io.StringIO()
    bar = progress.progress_bar(total=3, desc="suite", file=quiet, disable=True)
    assert isinstance(bar, tqdm)
    bar.update()
    bar.close()
    assert quiet.getvalue() == ""


def test_a_closed_stream_is_not_a_terminal():
    closed = io.StringIO()
    closed.close()
    assert progress._is_terminal(closed) is False  # isatty() raises ValueError on a closed file
    assert progress._is_terminal(object()) is False  # no isatty at all
    assert isinstance(progress.progress_bar(total=1, file=closed), progress.LineProgress)
