"""The package's layering rules, read from its source (no import of the modules).

No module uses another module's private (underscore) name: a name another module needs is
that module's public name (in its ``__all__`` where it has one) or it moves. Checked on
every ``from x import _y`` (multi-line, upper-case names such as ``_T`` included), every
``import x._y`` and every ``module._name`` attribute access across modules; a local alias
of a public name (``import one_line as _one_line``) is fine, as are dunder names.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "linear_engine"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(module: str, path: Path, level: int, name: str | None) -> str:
    """The absolute module a (relative) ``from`` import names."""
    if level == 0:
        return name or ""
    package = _module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    base = package[:len(package) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def violations(path: Path) -> list[str]:
    """Every use of another module's private name in the file at ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _module_name(path)
    found, modules = [], {}          # local name -> the module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _resolve(here, path, node.level, node.module)
            for alias in node.names:
                if source != here and _private(alias.name):
                    found.append(f"{path.name}:{node.lineno}: from {source} import {alias.name}")
                # `from . import cycle` binds a module: its attributes are checked below
                modules[alias.asname or alias.name] = f"{source}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if any(_private(part) for part in alias.name.split(".")):
                    found.append(f"{path.name}:{node.lineno}: import {alias.name}")
                modules[alias.asname or alias.name.split(".")[0]] = alias.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in modules and _private(node.attr) \
                and modules[node.value.id].startswith("linear_engine") \
                and modules[node.value.id] != here:
            found.append(f"{path.name}:{node.lineno}: {node.value.id}.{node.attr}")
    return found


FILES = sorted(PACKAGE.rglob("*.py"))


def test_the_checker_sees_each_kind_of_private_use(tmp_path):
    pkg = tmp_path / "linear_engine"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "mod.py").write_text(
        "from .. import cycle\n"
        "from ..cycle import (\n    public,\n    _T,\n)\n"
        "from . import _helper\n"
        "import linear_engine._internal\n"
        "from ..stroke import one_line as _one_line\n"
        "x = cycle._private_thing\ny = cycle.__name__\n")
    global PACKAGE
    old, PACKAGE = PACKAGE, pkg
    try:
        got = violations(pkg / "sub" / "mod.py")
    finally:
        PACKAGE = old
    assert got == ["mod.py:2: from linear_engine.cycle import _T",
                   "mod.py:6: from linear_engine.sub import _helper",
                   "mod.py:7: import linear_engine._internal",
                   "mod.py:9: cycle._private_thing"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_uses_another_modules_private_name(path):
    assert violations(path) == []


def test_every_results_cause_is_a_cause():
    """Each frozen result dataclass of the package types its ``cause`` as ``Cause``; the
    enum prints, formats and serialises as its value."""
    import dataclasses
    import json

    import linear_engine as le
    from linear_engine.cycle import CycleResult
    from linear_engine.optimal_control import OptimalLoadResult
    from linear_engine.optimization import OptimizationResult
    from linear_engine.results import Cause, SolveResult
    for cls in (SolveResult, CycleResult, OptimizationResult, OptimalLoadResult):
        hints = {f.name: f.type for f in dataclasses.fields(cls)}
        assert hints["cause"] in ("Cause", Cause), cls
    c = Cause.INTO_HEAD
    assert str(c) == f"{c}" == c == "stroke_into_head" and json.dumps(c) == '"stroke_into_head"'
    r = le.operating_point(le.EngineParams.from_preset("paper-eq3").replace(c_e=25.0), 1.0)
    assert type(r.cause) is Cause and r.to_dict(trajectory=False)["cause"] == r.cause.value
