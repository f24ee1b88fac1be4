"""Lazy public names (rig/core/exports.py): imported when first used, unknown names an AttributeError."""

from __future__ import annotations

import sys
import types

import pytest

from rig.core.exports import lazy_exports


def test_a_name_is_imported_when_first_used_and_another_is_an_attribute_error(monkeypatch):
    monkeypatch.delitem(sys.modules, "colorsys", raising=False)
    getattr_, dir_ = lazy_exports("pkg", {"colorsys": ("rgb_to_hsv",)})
    assert "colorsys" not in sys.modules and dir_() == ["rgb_to_hsv"]
    assert getattr_("rgb_to_hsv")(1.0, 0.0, 0.0) == (0.0, 1.0, 1.0) and "colorsys" in sys.modules
    with pytest.raises(AttributeError, match="module 'pkg' has no attribute 'hsv'"):
        getattr_("hsv")
    mod = types.ModuleType("pkg")
    mod.__getattr__ = getattr_  # type: ignore[method-assign]
    assert mod.rgb_to_hsv is sys.modules["colorsys"].rgb_to_hsv
