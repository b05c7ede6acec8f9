"""``x_max(lam)`` as something solvers call: counted, cached, warm-started,
and as a CasADi Function with its derivative for use inside CasADi graphs.
"""
from __future__ import annotations

import math

import casadi as ca

from .params import EngineParams, ParameterError
from .stroke import IntegrationError, SimOptions, SimResult, simulate

__all__ = ["XmaxEvaluator", "xmax_function", "Differentiable"]


class XmaxEvaluator:
    """Evaluates strokes for one parameter set, counting every integration.

    Results are cached by ``lam`` (a solver often asks for the value and the
    derivative at the same point), failures (``IntegrationError``) too, and
    each stroke starts its horizon search from the last turning time.

    Attributes
    ----------
    n_sim : int
        Strokes integrated so far (each with its sensitivities).
    log : list of SimResult
        Those strokes, in order.
    errors : list of Exception
        Failures swallowed by :func:`xmax_function` (which returns nan).
    t_guess : float or None
        The warm start of the next stroke, s: the last turning time (another
        evaluator of the same problem may set it).
    """

    def __init__(self, p: EngineParams, options: SimOptions | None = None):
        self.p, self.options = p, options or SimOptions()
        self.n_sim = 0
        self.log: list[SimResult] = []
        self.errors: list[Exception] = []
        self._cache: dict[float, SimResult] = {}
        self.t_guess: float | None = None

    def __call__(self, lam: float) -> SimResult:
        lam = float(lam)
        r = self._cache.get(lam)
        if r is None:
            try:
                r = simulate(self.p, lam, options=self.options, t_guess=self.t_guess)
            except IntegrationError as exc:
                # Cached too: solve's re-check and diagnosis ask again for the
                # same lam, and a failing stroke can run CVODES to its step limit.
                r = exc
            else:
                self.n_sim += int(r.n_integrations > 0)    # the flat branch integrates nothing
                self.log.append(r)
                if r.moves:
                    self.t_guess = r.t_turn
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[lam] = r
        if isinstance(r, IntegrationError):
            raise r.with_traceback(None)
        return r


    def value(self, lam: float, field: str) -> float:
        """``getattr(self(lam), field)``, or nan with the failure kept in ``errors``.

        For CasADi callbacks: an exception would cross CasADi's C++ with a
        traceback; nan makes the solver fail and the reason stays for the result.
        """
        try:
            return getattr(self(lam), field)
        except (ParameterError, IntegrationError) as exc:
            self.errors.append(exc)
            return math.nan


class Differentiable(ca.Callback):
    """A Python function ``f: R^n -> R^m`` and its Jacobian as one CasADi Function.

    It embeds in MX graphs (``nlpsol``, ``rootfinder``); its Jacobian is the
    Callback ``jacobian(x)`` (an ``m x n`` array): no finite differences, no
    second derivatives (use a quasi-Newton Hessian with it).

    Parameters
    ----------
    name : str
    value, jacobian : callable
        ``value(x) -> (m,)`` and ``jacobian(x) -> (m, n)`` for ``x`` of shape ``(n,)``.
    n_in, n_out : int
        ``n`` and ``m``.
    names : (str, str)
        The names of the input and of the output.
    """

    def __init__(self, name: str, value, jacobian, n_in: int = 1, n_out: int = 1,
                 names: tuple[str, str] = ("i0", "o0")):
        ca.Callback.__init__(self)
        self.value, self.jacobian, self.n, self.m, self.names = value, jacobian, n_in, n_out, names
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return self.names[0]

    def get_name_out(self, i):
        return self.names[1]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [ca.DM(self.value(arg[0].full().ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jacobian(name, self, opts)    # keep it alive with self
        return self._jac


class _Jacobian(ca.Callback):
    """The Jacobian of a :class:`Differentiable`: inputs ``x`` and the nominal output."""

    def __init__(self, name, f: Differentiable, opts):
        ca.Callback.__init__(self)
        self.f = f
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.f.m if i else self.f.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.f.m, self.f.n)

    def eval(self, arg):
        return [ca.DM(self.f.jacobian(arg[0].full().ravel()))]


def xmax_function(p: EngineParams, options: SimOptions | None = None,
                  evaluator: XmaxEvaluator | None = None) -> ca.Function:
    """``x_max(lam)`` (m) as a CasADi Function with its first derivative.

    It embeds in MX graphs (``nlpsol``, ``rootfinder``); its Jacobian is the
    same stroke's ``dx_max_dlam`` (one integration for both). No second derivatives: use
    a quasi-Newton Hessian with it. The returned object holds the evaluator
    (``.ev``) whose ``n_sim`` counts the strokes integrated.
    """
    ev = evaluator or XmaxEvaluator(p, options)
    f = Differentiable("x_max", lambda lam: ev.value(float(lam[0]), "x_max"),
                       lambda lam: ev.value(float(lam[0]), "dx_max_dlam"), names=("lam", "x_max"))
    f.ev = ev
    return f
