"""The shipped files by name (rig/profile/catalog.py): ``paper/sine_025hz`` is the shipped 0.25 Hz case with or
without ``.yaml``, nothing outside the shipped folder is reachable by name, a path that exists always wins, and a
misspelt shipped name gets a suggestion."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import REPO

from rig.core.errors import ProfileError
from rig.core.yamlio import load_yaml_file
from rig.profile import catalog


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
