"""The SciPy baseline (method "scipy"): what it may import, and strokes near the head."""
import ast
from pathlib import Path

import pytest

import linear_engine as le
from linear_engine import reference
from linear_engine.solvers.scipy_baseline import x_max_scipy

PACKAGE = Path(le.__file__).parent


def _imports(path: Path) -> set[str]:
    """Module names ``path`` imports at module level (``if TYPE_CHECKING:`` blocks skipped),
    relative imports resolved inside the package, as paths relative to the package."""
    tree = ast.parse(path.read_text())
    here = path.relative_to(PACKAGE).parent.parts
    out: set[str] = set()

    def visit(nodes):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, (ast.If, ast.Try)):
                visit(node.body + node.orelse + getattr(node, "finalbody", []) +
                      [n for h in getattr(node, "handlers", []) for n in h.body])
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level == 0:
                    out.add(node.module)
                    continue
                base = here[:len(here) - node.level + 1]
                mods = [node.module] if node.module else [a.name for a in node.names]
                out.update("linear_engine." + ".".join((*base, *m.split("."))) for m in mods)
    visit(tree.body)
    return out


def _module_file(name: str) -> Path | None:
    rel = name.split(".")[1:]
    for cand in (PACKAGE.joinpath(*rel).with_suffix(".py"), PACKAGE.joinpath(*rel, "__init__.py")):
        if cand.exists():
            return cand
    return None


@pytest.mark.parametrize("module", ["solvers/scipy_baseline.py", "limits.py", "reference.py"])
def test_imports_no_casadi_directly_or_through_the_package(module):
    seen, todo = set(), [PACKAGE / module]
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for name in _imports(path):
            assert name.split(".")[0] != "casadi", f"{path.relative_to(PACKAGE)} imports {name}"
            if name.startswith("linear_engine."):
                f = _module_file(name)
                if f is not None and f.name != "__init__.py":
                    todo.append(f)
    assert len(seen) >= 2 or module == "reference.py"


def test_the_import_check_can_fail():
    names = _imports(PACKAGE / "xmax.py")
    assert "casadi" in names and "linear_engine.stroke" in names


# Issue 11 item 5: lam_min's stroke turns 2.9e-6 m (1.5e-4 x_m) short of the head;
# a DOP853 trial stage beyond the head ended the solve ("solve_ivp stepped beyond
# a cylinder head") although the stroke resolves and brackets the root.
NEAR_HEAD = le.EngineParams.from_preset("paper-eq3").replace(
    b_l=0.03792914104181076, p_l=181766.3800234397, p_r=99749.58129555781,
    q_in=6.904762927406849, x_s=0.018795345195964538, n=1.5429701555375743,
    x_m=0.019087520368303818, m_s=10.406171374853042, x0=-0.018742210150136912,
    p_l_at=0.0016304615851899034, p_r_at=-0.015458722688579793)


def test_a_stroke_that_turns_near_the_head_is_integrated():
    p = NEAR_HEAD
    x, _ = x_max_scipy(p, p.lam_min)
    assert abs(x - reference.x_max(p, p.lam_min)) <= 1e-12


def test_solve_brackets_with_a_bound_whose_stroke_turns_near_the_head():
    p = NEAR_HEAD
    r = le.solve(p, "scipy")
    assert r.converged, r.message
    assert abs(reference.x_max(p, r.lam) - p.x_s) <= 1e-12


def test_a_bound_whose_stroke_reaches_the_head_counts_as_x_m():
    # lam_min low enough that its stroke comes within HEAD_GAP x_m of the head.
    p = NEAR_HEAD.replace(lam_min=0.01)
    r = le.solve(p, "scipy")
    assert r.converged, r.message
    assert r.history[0].lam == p.lam_min and r.history[0].x_max == p.x_m


def test_kickback_head_and_exponent_and_viscous_friction():
    # The keys x_mr, n_r (closed form) and c_f (against newton) reach the baseline's
    # hand-written right-hand side too.
    eq3 = le.EngineParams.from_preset("paper-eq3")
    p = eq3.replace(x_mr=0.03, n_r=1.4)
    r = le.solve(p, "scipy")
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-9, r.message
    x, _ = x_max_scipy(p, 1.2)
    assert abs(x - reference.x_max(p, 1.2)) <= 1e-12
    q = eq3.replace(c_f=5.0)
    r, ref = le.solve(q, "scipy"), le.solve(q, "newton")
    assert r.converged and ref.converged and abs(r.lam - ref.lam) <= 1e-9
