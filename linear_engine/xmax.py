"""``x_max(lam)`` as something solvers call: counted, cached, warm-started,
and as a CasADi Function with its derivative for use inside CasADi graphs.
"""
from __future__ import annotations

import math

import casadi as ca

from .params import EngineParams, ParameterError
from .stroke import IntegrationError, SimOptions, SimResult, simulate

__all__ = ["XmaxEvaluator", "xmax_function"]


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
                # same lam, and a failing stroke can take CVODES 0.3 s.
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


class _Jacobian(ca.Callback):
    def __init__(self, name, ev: XmaxEvaluator, opts):
        ca.Callback.__init__(self)
        self.ev = ev
        self.construct(name, opts)

    def get_n_in(self):
        return 2            # lam, and the nominal output x_max

    def get_n_out(self):
        return 1

    def eval(self, arg):
        return [self.ev.value(float(arg[0]), "dx_max_dlam")]


class _Xmax(ca.Callback):
    def __init__(self, name, ev: XmaxEvaluator, opts):
        ca.Callback.__init__(self)
        self.ev = ev
        self.construct(name, opts)

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return "lam"

    def get_name_out(self, i):
        return "x_max"

    def eval(self, arg):
        return [self.ev.value(float(arg[0]), "x_max")]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jacobian(name, self.ev, opts)    # keep it alive with self
        return self._jac


def xmax_function(p: EngineParams, options: SimOptions | None = None,
                  evaluator: XmaxEvaluator | None = None) -> ca.Function:
    """``x_max(lam)`` (m) as a CasADi Function with its first derivative.

    It embeds in MX graphs (``nlpsol``, ``rootfinder``); its Jacobian is the
    same stroke's ``dx_max_dlam`` (one integration for both). No second derivatives: use
    a quasi-Newton Hessian with it. The returned object holds the evaluator
    (``.ev``) whose ``n_sim`` counts the strokes integrated.
    """
    ev = evaluator or XmaxEvaluator(p, options)
    f = _Xmax("x_max", ev, {"enable_fd": False})
    return f
