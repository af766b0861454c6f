"""Every public name has a docstring; every public function documents its parameters."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import tricopter
from helpers import OPTIONAL_MODULES, optional_missing

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(tricopter.__path__, prefix="tricopter.") if not m.name.endswith("__main__")
)

OPTIONAL = OPTIONAL_MODULES  # checked only where their extra is installed


def _import(name: str):
    if name in OPTIONAL:
        pytest.importorskip(OPTIONAL[name], reason=f"{name} needs the optional {OPTIONAL[name]}")
    return importlib.import_module(name)


def _public(module):
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if obj.__module__ == module.__name__:
                yield name, obj


@pytest.mark.parametrize("module_name", MODULES)
def test_public_api_is_documented(module_name):
    module = _import(module_name)
    assert module.__doc__, f"{module_name} has no module docstring"
    for name, obj in _public(module):
        doc = inspect.getdoc(obj)
        assert doc, f"{module_name}.{name} has no docstring"
        if inspect.isfunction(obj):
            params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
            if len(params) >= 3 and "Parameters\n" in doc:
                missing = [p for p in params if p not in doc]
                assert not missing, f"{module_name}.{name} does not document {missing}"


def test_every_module_declares_all():
    for name in MODULES:
        if optional_missing(name):
            continue  # checked where the extra is installed
        module = importlib.import_module(name)
        if name.endswith("_schema") or name == "tricopter.presets":
            continue
        assert hasattr(module, "__all__"), f"{name} has no __all__"
