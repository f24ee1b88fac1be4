"""Plugins as a user brings them: installed entry points (the examples/ package), package.module:Class paths, and
broken plugins reported in one line."""

from __future__ import annotations

import pytest
from helpers import REPO, SHORT_PROFILE, make_profile, rig

from rig.controllers import REGISTRY as CONTROLLERS
from rig.controllers import controller_class, controller_names
from rig.core.errors import InputError, UnknownNameError
from rig.core.registry import Registry
from rig.drivers import REGISTRY as BACKENDS
from rig.drivers import backend_class
from rig.drivers.base import Backend
from rig.run.plan import RunRequest
from rig.run.supervisor import run


def test_the_installed_example_plugins_are_found_with_their_origin():
    assert "state_feedback" in controller_names(), "the examples/ package is not installed: pip install -e examples"
    (ctl,) = [e for e in CONTROLLERS.entries() if e.name == "state_feedback"]
    (be,) = [e for e in BACKENDS.entries() if e.name == "linear_cylinder"]
    for e in (ctl, be):
        assert e.origin.startswith("plugin (rig-examples "), e
    assert ctl.target == "rig_examples.state_feedback:StateFeedback"
    assert controller_class("state_feedback").name == "state_feedback"
    assert [e.origin for e in CONTROLLERS.entries() if e.name == "arnnc"] == ["built-in"]


def test_a_run_with_the_plugin_controller_and_backend_from_the_command_line(tmp_path):
    r = rig(
        "run",
        str(REPO / "examples" / "profiles" / "example.yaml"),
        "--rerun",
        "off",
        "--out",
        str(tmp_path / "r"),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PASS" in r.stdout


def test_a_module_path_names_a_controller_and_a_backend(tmp_path):
    prof = make_profile(SHORT_PROFILE, ["duration_s=1", "metrics.window_s=0.5"])
    res = run(
        RunRequest(
            prof,
            controller="rig_examples.state_feedback:StateFeedback",
            backend="rig_examples.linear_cylinder:LinearCylinder",
            out_dir=tmp_path / "r",
            rerun="off",
        )
    )
    assert res.outcome == "PASS", res.reason
    assert res.record["controller"]["name"] == "state_feedback"
    assert res.record["backend"]["name"] == "linear_cylinder"


def test_profile_parameters_reach_a_plugin_controller(tmp_path):
    prof = make_profile(
        SHORT_PROFILE, ["controller.name=state_feedback", "controller.params.state_feedback.k_x_v_per_m=123"]
    )
    assert prof.params_for("state_feedback").k_x_v_per_m == 123
    with pytest.raises(InputError, match=r"controller\.params\.state_feedback\.k_x: unknown field"):
        make_profile(SHORT_PROFILE, ["controller.params.state_feedback.k_x=1"])


@pytest.fixture
def broken_distribution(tmp_path, monkeypatch):
    """An installed distribution whose entry points are broken: one cannot import, one is not a controller."""
    info = tmp_path / "broken_plugins_dist-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugins-dist\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[rig.controllers]\nghost = no_such_package.law:Law\nnot_a_controller = json:JSONDecoder\n"
        "arnnc = no_such_package.law:Shadow\n[rig.backends]\nghost_backend = no_such_package.io:IO\n"
        "socketcan = no_such_package.io:Shadow\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield


def test_a_broken_plugin_is_one_line_and_never_breaks_the_listing(broken_distribution):
    with pytest.raises(
        InputError,
        match=r"^controller plugin 'ghost' \(no_such_package.law:Law\): cannot load it: "
        r"ModuleNotFoundError",
    ):
        controller_class("ghost")
    with pytest.raises(InputError, match="is not a subclass of rig.controllers.base.Controller"):
        controller_class("not_a_controller")
    with pytest.raises(InputError, match="backend plugin 'ghost_backend'"):
        backend_class("ghost_backend")
    listed = {e.name: e for e in CONTROLLERS.entries()}
    assert "cannot load" in listed["ghost"].description
    assert listed["arnnc"].origin == "built-in", "a plugin must not shadow a built-in name"
    assert controller_class("arnnc").__module__ == "rig.controllers.backstepping.laws"
    assert backend_class("socketcan").__module__ == "rig.drivers.can.backend", "nor an alias of one"
    assert [e.origin for e in BACKENDS.entries() if e.name == "socketcan"] == ["built-in"]


def test_an_alias_names_a_built_in_and_is_not_one():
    builtins = {"can": ("rig.drivers.can.backend", "CANBackend", "the CAN DAQ")}
    reg = Registry("backend", "rig.no_such_group", builtins, Backend, {"old": "can"})
    assert reg.get("old") is reg.get("can") and reg.names() == ["can"] and reg.canonical("old") == "can"
    with pytest.raises(ValueError, match="an alias names a built-in and is not one"):
        Registry("backend", "rig.no_such_group", builtins, Backend, {"old": "nope"})
    with pytest.raises(ValueError, match="an alias names a built-in and is not one"):
        Registry("backend", "rig.no_such_group", builtins, Backend, {"can": "can"})


@pytest.mark.parametrize(
    "name, words",
    [
        ("nope", "unknown controller 'nope'; valid controllers: arc, arnnc, arnnc_plus, baseline, drc"),
        ("json:Nope", "module json has no Nope"),
        ("no_such_module:X", "cannot import no_such_module"),
    ],
)
def test_unknown_names_say_what_is_valid(name, words):
    with pytest.raises((UnknownNameError, InputError), match=words.replace("(", r"\(")):
        controller_class(name)
