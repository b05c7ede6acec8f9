"""The solver-study collection: named parameter sets spanning the hard regimes,
each with its reference root ``lam*``.

The cases are data (``collection.toml`` in the package): a base preset, the
keys it overrides, a short description, tags, and ``lam*`` with the method
that produced it. ``c_e = 0``: the closed form
(:func:`linear_engine.reference.lam_star`). ``c_e > 0``: a tight SciPy solve
(``solve_ivp`` DOP853 at ``rtol = 1e-13`` with a ``v = 0`` event, and
``brentq``; method ``"scipy"`` of :func:`~linear_engine.solvers.solve`),
cross-checked by Newton on the CVODES strokes; ``reference_tol`` bounds the
error of the stored ``lam*`` (see :func:`reference_of`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import sys
from importlib import resources

from . import reference
from .params import EngineParams, ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Case", "cases", "TAGS", "reference_of"]

#: Every tag a case may carry.
TAGS = ("symmetric", "non-symmetric", "load", "no-load", "friction", "bdc", "near-flat",
        "near-head", "high-cr", "n-near-1", "heavy", "light")

#: What each tag means (the rule that assigned it).
TAG_RULES = {
    "symmetric": "x0 = -x_s and p_r_at = -x_s (the presets' geometry)",
    "non-symmetric": "x0 or p_r_at off -x_s",
    "load": "generator load c_e > 0 (no closed form)",
    "no-load": "c_e = 0 (closed-form lam*)",
    "friction": "f_f > 0",
    "bdc": "over paper-bdc (p_l read at the bottom dead centre +x_s)",
    "near-flat": "lam* > 0.8 lam_f, the edge of the flat branch (the piston barely moves)",
    "near-head": "x0 within 2% of x_m of the left head (a fast, stiff start)",
    "high-cr": "compression ratio (x_m + x_s) / (x_m - x_s) >= 15",
    "n-near-1": "polytropic exponent n <= 1.05",
    "heavy": "translator mass m_s >= 10 kg",
    "light": "translator mass m_s <= 0.5 kg",
}


@dataclasses.dataclass(frozen=True)
class Case:
    """One problem of the collection.

    Attributes
    ----------
    name : str
    description : str
    tags : tuple of str
        Members of ``TAGS``.
    params : EngineParams
    lam_star : float
        Reference root, dimensionless.
    reference_method : {"closed form", "scipy"}
    reference_tol : float
        Bound on ``|lam_star - true root|``, dimensionless.
    base : str
        The preset the overrides apply to.
    overrides : dict
        The keys set over ``base``.
    """

    name: str
    description: str
    tags: tuple
    params: EngineParams
    lam_star: float
    reference_method: str
    reference_tol: float
    base: str
    overrides: dict = dataclasses.field(default_factory=dict, hash=False, compare=False)


@functools.lru_cache(maxsize=1)
def _load() -> tuple:
    text = resources.files(__package__).joinpath("collection.toml").read_text(encoding="utf-8")
    out = []
    for row in tomllib.loads(text)["case"]:
        unknown = set(row["tags"]) - set(TAGS)
        if unknown:
            raise ParameterError("tags", sorted(unknown), f"case {row['name']}: must be in TAGS")
        out.append(Case(row["name"], row["description"], tuple(row["tags"]),
                        EngineParams.from_dict(row["set"], base=row["base"]),
                        float(row["lam_star"]), row["reference_method"],
                        float(row["reference_tol"]), row["base"], dict(row["set"])))
    return tuple(out)


def cases(tag: str | None = None) -> tuple:
    """The cases of the collection, in file order; only those with ``tag`` if given.

    Raises
    ------
    ParameterError
        When ``tag`` is not one of ``TAGS``.
    """
    if tag is not None and tag not in TAGS:
        raise ParameterError("tag", tag, f"must be one of {', '.join(TAGS)}")
    return tuple(c for c in _load() if tag is None or tag in c.tags)


def reference_of(p: EngineParams) -> tuple[float, str, float]:
    """``(lam*, method, tolerance)`` for ``p``: how the collection's references are made.

    ``c_e = 0``: the closed form, tolerance 1e-12. Otherwise the SciPy solve
    (DOP853 at rtol 1e-13 with an event, brentq to 4 eps) and Newton on the
    CVODES strokes at tol 1e-13 m (1e-12 m where 1e-13 cannot be confirmed);
    tolerance twice their difference, at least 1e-11.

    Raises
    ------
    RuntimeError
        When either solve does not converge (no reference then).
    """
    if p.c_e == 0:
        return reference.lam_star(p), "closed form", 1e-12
    from .solvers import solve         # here: reading the collection needs no CasADi
    a = solve(p, "scipy", tol=1e-12, rtol=1e-13)
    b = solve(p, "newton", lam0=1.0, tol=1e-13)
    if not b.converged:
        b = solve(p, "newton", lam0=1.0, tol=1e-12)
    if not (a.converged and b.converged):
        raise RuntimeError(f"no reference: scipy: {a.message}; newton: {b.message}")
    return a.lam, "scipy", max(1e-11, float(f"{2 * abs(a.lam - b.lam):.1e}"))


def flat_edge_lam(p: EngineParams) -> float:
    """``lam_f = sqrt(G / K)`` where the net force at rest at ``x0`` vanishes (inf if never)."""
    g = reference.force(p, p.x0, 0.0)
    k = g - reference.force(p, p.x0, 1.0)
    return math.sqrt(g / k) if g > 0 and k > 0 else math.inf
