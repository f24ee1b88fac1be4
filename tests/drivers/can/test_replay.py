from __future__ import annotations

from helpers import rig


def test_replay_of_a_bad_record_is_one_line(tmp_path):
    for content in ("{not json", "{}", "[1,2]"):
        d = tmp_path / f"r{len(content)}"
        d.mkdir()
        (d / "record.json").write_text(content)
        (d / "bus.log").write_text("")
        r = rig("replay", d)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, content
