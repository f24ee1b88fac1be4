"""The shipped files by name (rig/profile/catalog.py): ``paper/sine_025hz`` is the shipped 0.25 Hz case with or
without ``.yaml``, nothing outside the shipped folder is reachable by name, a path that exists always wins, and a
misspelt shipped name gets a suggestion."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import REPO, one_line, rig

from rig.core.errors import ProfileError
from rig.core.yamlio import load_yaml_file
from rig.profile import catalog
from rig.profile.catalog import shipped_root, short_names


def test_the_shipped_files_are_the_yaml_files_of_the_profiles_folder():
    root = catalog.shipped_root()
    assert (root / "__init__.py").is_file()  # the rig.profiles package, as installed or in the checkout
    files = catalog.shipped_files()
    assert files == sorted(files) and all(p.suffix == ".yaml" and p.is_file() for p in files)
    assert {root / "paper" / "sine_025hz.yaml", root / "stations" / "virtual_demo.yaml"} <= set(files)
    # every shipped YAML file of the checkout, in its folders (campaigns/, identify/, paper/, stations/)
    assert {p.relative_to(root) for p in files} == {p.relative_to(REPO / "profiles")
                                                    for p in (REPO / "profiles").rglob("*.yaml")}  # fmt: skip


def test_a_shipped_file_is_named_by_its_path_without_yaml(tmp_path):
    assert catalog.shipped_name(catalog.shipped_root() / "paper" / "sine_025hz.yaml") == "paper/sine_025hz"
    assert catalog.shipped_name(catalog.shipped_root() / "stations" / "vcan0.yaml") == "stations/vcan0"
    own = tmp_path / "paper" / "sine_025hz.yaml"
    own.parent.mkdir()
    own.write_text("a: 1\n")
    assert catalog.shipped_name(own) is None  # the same name elsewhere is not a shipped file


@pytest.mark.parametrize("name", ["paper/sine_025hz", "paper/sine_025hz.yaml"])
def test_a_shipped_name_finds_its_file_with_or_without_yaml(name):
    assert catalog.shipped(name) == catalog.shipped_root() / "paper" / "sine_025hz.yaml"


@pytest.mark.parametrize(
    "name",
    ["paper/sine_025h", "paper", "../pyproject", "paper/../../pyproject.toml", "/etc/hostname", "sine_025hz"],
)
def test_nothing_but_a_shipped_file_is_found_by_name(name):
    with pytest.raises(FileNotFoundError):
        catalog.shipped(name)


def test_a_path_that_exists_wins_over_the_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert catalog.spec_path("paper/sine_025hz") == catalog.shipped_root() / "paper" / "sine_025hz.yaml"
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "sine_025hz.yaml").write_text("mine: 1\n")
    assert catalog.spec_path("paper/sine_025hz.yaml") == Path("paper/sine_025hz.yaml")  # the user's own
    assert catalog.spec_path("paper/sine_025hz") == catalog.shipped_root() / "paper" / "sine_025hz.yaml"
    assert catalog.spec_path("nowhere/x.yaml") == Path("nowhere/x.yaml")  # as given: the loader says it is missing


def test_a_misspelt_shipped_name_gets_a_suggestion(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ProfileError) as e:
        load_yaml_file(Path("paper/sine_025h"))
    assert str(e.value).startswith("paper/sine_025h: no such file; did you mean 'paper/sine_025hz' or ")  # best first


def test_a_spec_file_names_a_shipped_profile_by_name_and_a_missing_one_in_one_line(tmp_path):
    camp = tmp_path / "c.yaml"
    camp.write_text("schema_version: 1\nname: c\nprofiles: [paper/sine_025hz]\ncontrollers: [baseline]\nseeds: [1]\n")
    assert rig("validate", camp).returncode == 0
    suite = tmp_path / "s.yaml"
    suite.write_text(
        "schema_version: 1\nname: s\ncontrollers: [baseline]\nprofiles: [paper/step.yaml, paper/nothing]\n"
    )
    line = one_line(rig("validate", suite), 2)
    assert "profiles.1: no such profile file 'paper/nothing'" in line and "no shipped file of that name" in line
    # a file beside the spec file wins over the shipped one of the same name
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "step.yaml").write_text("not: [a profile\n")
    assert str(tmp_path / "paper" / "step.yaml") in one_line(rig("validate", suite), 2)


def test_an_error_names_a_shipped_file_by_its_name_not_its_installed_path():
    line = one_line(rig("run", "paper/sine_025hz", "--set", "duration_s=x"), 2)
    assert line.startswith("rig: error: paper/sine_025hz: duration_s:") and str(shipped_root()) not in line
    assert short_names(f"{shipped_root()}/stations/can0.yaml: backend: x") == "stations/can0: backend: x"


def test_rig_list_dbc_prints_the_shipped_device_files_with_their_paths():
    lines = rig("list", "--dbc").stdout.splitlines()
    kinds = {ln.split()[1]: ln.split()[0] for ln in lines}
    assert kinds == {"daq.dbc": "dbc", "demo_io.dbc": "dbc", "rig_daq401.eds": "eds"}
    assert all(Path(ln.split()[2]).is_file() for ln in lines)
