"""Solver return codes in words: what each code the project's solvers can return
means, the :class:`~linear_engine.results.Cause` it maps to, and what to try.

Three families, each a table of :class:`Code` keyed by the code as the solver
spells it (docs/numerics.md, "Solver return codes"):

- :data:`IPOPT`: IPOPT's return statuses (``nlpsol`` and ``Opti`` stats'
  ``return_status``), for ``ipopt`` and ``collocation`` (strokes and cycles),
  ``optimize`` and ``optimal_load``.
- :data:`NEWTON` and :data:`KINSOL`: CasADi's ``rootfinder`` plugins the project
  uses (``newton`` and ``kinsol`` in ``backend="casadi"`` of ``newton`` and
  ``shooting``; ``newton`` in the cycle's ``shooting``).
- :data:`CVODES`: the flags CVODES returns through CasADi's integrators.

A solver's status is data; a result's message must say in words what happened
and what to try, never carry an empty or bare code: :func:`ipopt_status`,
:func:`collocation_status`, :func:`rootfinder_status` and :func:`cvodes_flag`
give ``(cause, sentence)``, the sentence naming the code
(:func:`linear_engine.cvodes.reason` puts a CVODES failure's words after its flag).
"""
from __future__ import annotations

import dataclasses
import re

from .results import Cause

__all__ = ["Code", "IPOPT", "IPOPT_SUCCESS", "NEWTON", "KINSOL", "CVODES",
           "ipopt_status", "collocation_status", "rootfinder_status", "cvodes_flag"]


@dataclasses.dataclass(frozen=True)
class Code:
    """One return code of a solver, in words.

    Attributes
    ----------
    name : str
        The code as the solver reports it (``""`` for newton's empty status).
    cause : Cause
        What a result that ends on this code reports as its cause.
    what : str
        What happened, in words.
    fix : str
        What to try.
    """

    name: str
    cause: Cause
    what: str
    fix: str


def _table(cause: Cause, *rows: tuple) -> dict:
    return {name: Code(name, cause, what, fix) for name, what, fix in rows}


_START = "start from another point or use another method"

#: IPOPT's return statuses (every value of its ``ApplicationReturnStatus`` that
#: CasADi names). Causes are the ones a stroke and a cycle share: a caller that
#: knows more (a root outside the bounds, no periodic orbit) says so itself.
IPOPT: dict = {
    **_table(
        Cause.CONVERGED,
        ("Solve_Succeeded", "IPOPT met its tolerances at a (local) solution",
         "nothing to do: the answer is still re-checked by simulation"),
        ("Solved_To_Acceptable_Level", "IPOPT met only its looser 'acceptable' tolerances "
         "(acceptable_tol, acceptable_constr_viol_tol) for several iterations in a row, not "
         "the desired ones", "the re-check decides; if it fails, loosen tol or start nearer "
         "the answer")),
    **_table(
        Cause.MAX_ITERATIONS,
        ("Maximum_Iterations_Exceeded", "IPOPT reached its iteration limit (max_iter) "
         "before meeting its tolerances", "raise max_iter or start nearer the answer"),
        ("Maximum_CpuTime_Exceeded", "IPOPT reached its CPU-time limit (max_cpu_time) "
         "before meeting its tolerances", "raise max_cpu_time or start nearer the answer"),
        ("Maximum_WallTime_Exceeded", "IPOPT reached its wall-clock limit (max_wall_time) "
         "before meeting its tolerances", "raise max_wall_time or start nearer the answer")),
    **_table(
        Cause.SOLVER_FAILURE,
        # square problems (as many equations as unknowns) only: the feasibility forms
        ("Feasible_Point_Found", "IPOPT found a point that satisfies the equations of a "
         "square problem (as many equations as unknowns), without its usual optimality "
         "test", "the re-check decides; if it fails, " + _START),
        ("Infeasible_Problem_Detected", "IPOPT converged to a point of local "
         "infeasibility: no point near it meets the constraints inside the bounds, so "
         "the problem may have no solution there", "widen the bounds, loosen the "
         "constraints, or start elsewhere"),
        ("Search_Direction_Becomes_Too_Small", "IPOPT's step became too small to change "
         "the unknowns in double precision before its tolerances were met (tol may be "
         "finer than the problem resolves)", "loosen tol or start from another point"),
        ("Diverging_Iterates", "IPOPT's iterates grew without bound (past "
         "diverging_iterates_tol): an unbounded unknown ran away",
         "bound the unknowns or start nearer the answer"),
        ("User_Requested_Stop", "IPOPT was stopped by its iteration callback or an "
         "interrupt", "run it again without interrupting it"),
        ("Restoration_Failed", "IPOPT's line search failed and its restoration phase "
         "(a search for a less infeasible point) found none, often where the constraints' "
         "Jacobian is singular or the functions are not smooth", _START),
        ("Error_In_Step_Computation", "IPOPT could not compute a step: its linear system "
         "stayed singular however much it was regularized", _START),
        ("Not_Enough_Degrees_Of_Freedom", "the NLP has more equality constraints than "
         "free unknowns (bounds that fix an unknown, lower = upper, count as fixed)",
         "widen the bounds so that the unknowns can move, or drop a constraint"),
        ("Invalid_Problem_Definition", "IPOPT rejected the problem as posed (e.g. a lower "
         "bound above its upper bound)", "check the bounds and the start"),
        ("Invalid_Option", "IPOPT rejected an option's name or value",
         "check the IPOPT options passed (optimization.IPOPT_OPTIONS, a method's Options)"),
        ("Invalid_Number_Detected", "IPOPT met NaN or Inf in a function value or "
         "derivative (a stroke or cycle that fails to integrate gives NaN)",
         "see the first failed stroke or cycle if one is named; start from another "
         "point or narrow the bounds"),
        ("Unrecoverable_Exception", "IPOPT stopped on an internal error it cannot "
         "recover from", "run it with print_level > 0 to see IPOPT's output, or use "
         "another method"),
        ("NonIpopt_Exception_Thrown", "an error outside IPOPT (in a function it "
         "evaluated) stopped it", "see the error printed before; " + _START),
        ("Insufficient_Memory", "IPOPT ran out of memory",
         "use a coarser mesh (n_mesh, n_intervals) or free memory"),
        ("Internal_Error", "IPOPT reported an internal error (a solver return it does not "
         "know)", "use another method"),
    ),
}

#: The statuses counted as solved (as the callers count them; ``Feasible_Point_Found``,
#: which CasADi counts too, is left to the re-check).
IPOPT_SUCCESS = frozenset(n for n, c in IPOPT.items() if c.cause is Cause.CONVERGED)

#: CasADi's ``newton`` rootfinder: the only statuses it sets. ``""`` is the status
#: it leaves (CasADi sets none) when its line search fails.
NEWTON: dict = {
    "success": Code("success", Cause.CONVERGED, "the largest residual met abstol, or the "
                    "Newton step fell below abstolStep",
                    "nothing to do: the answer is still re-checked by simulation"),
    "max_iteration_reached": Code(
        "max_iteration_reached", Cause.MAX_ITERATIONS, "Newton used its iteration limit "
        "(max_iter) before the largest residual met abstol",
        "raise max_iter or start nearer the root"),
    "": Code("", Cause.SOLVER_FAILURE, "its line search halved the Newton step until it "
             "fell below abstolStep without lowering the largest residual: no step made "
             "progress "
             "(a Jacobian that does not match the residual, such as an integrator's "
             "round-off near the root, or a minimum of the residual that is not a root)",
             "loosen tol, tighten the integrator's rtol, start from another point, or "
             "use another method"),
}

_KIN_START = "start nearer the root or use plugin='newton'"

#: CasADi's ``kinsol`` rootfinder (KINSOL's flags as CasADi's stats name them).
KINSOL: dict = {
    **_table(
        Cause.CONVERGED,
        ("KIN_SUCCESS", "the scaled residual met KINSOL's tolerance",
         "nothing to do: the answer is still re-checked by simulation"),
        ("KIN_INITIAL_GUESS_OK", "the start already met KINSOL's tolerance",
         "nothing to do: the answer is still re-checked by simulation"),
        # KINSOL counts it a success (flag >= 0), CasADi too: the re-check decides
        ("KIN_STEP_LT_STPTOL", "KINSOL stopped because its scaled step fell below its step "
         "tolerance: the point may be a root, or the iteration may have made no more "
         "progress", "the re-check decides; if it fails, loosen tol or use "
         "plugin='newton'")),
    "KIN_MAXITER_REACHED": Code(
        "KIN_MAXITER_REACHED", Cause.MAX_ITERATIONS, "KINSOL reached its own iteration "
        "limit (200; CasADi hands max_iter to KINSOL as its largest scaled step, not as an "
        "iteration limit)", _KIN_START),
    **_table(
        Cause.SOLVER_FAILURE,
        ("KIN_LINESEARCH_NONCONV", "KINSOL's line search found no point distinct enough "
         "from the current one that lowers the residual enough (near a root, the "
         "residual's round-off; or a Jacobian that does not match it)",
         "loosen tol or " + _KIN_START),
        ("KIN_MXNEWT_5X_EXCEEDED", "five steps in a row were as long as KINSOL's largest "
         "allowed step (CasADi sets it to max_iter): the residual may level off above "
         "zero, or the root lies farther than those steps reach", _KIN_START),
        ("KIN_LINESEARCH_BCFAIL", "KINSOL's line search failed its beta-condition again "
         "and again: the iteration made too little progress", _KIN_START),
        ("KIN_LINSOLV_NO_RECOVERY", "KINSOL's linear solver failed recoverably but could "
         "not recover", _KIN_START),
        ("KIN_LINIT_FAIL", "KINSOL's linear solver could not be initialized",
         "use plugin='newton'"),
        ("KIN_LSETUP_FAIL", "setting up KINSOL's linear solver failed: the Jacobian had "
         "NaN or Inf, or could not be factorized", _KIN_START),
        ("KIN_LSOLVE_FAIL", "KINSOL's linear solve failed (a singular Jacobian)",
         _KIN_START),
        ("KIN_SYSFUNC_FAIL", "the residual failed (NaN or Inf, a failed integration) in "
         "a way KINSOL cannot recover from", _KIN_START),
        ("KIN_FIRST_SYSFUNC_ERR", "the residual failed (NaN or Inf) at its first call",
         "check the start; " + _KIN_START),
        ("KIN_REPTD_SYSFUNC_ERR", "the residual failed (NaN or Inf, a failed "
         "integration) again and again after KINSOL shortened its step", _KIN_START),
        # SUNDIALS names no flag of a failed residual: CasADi's stats then read "NONE"
        ("NONE", "KINSOL stopped with a flag its library does not name: the residual "
         "failed (NaN or Inf, a failed integration) at its first call or again and again "
         "(KIN_FIRST_SYSFUNC_ERR, KIN_REPTD_SYSFUNC_ERR or KIN_SYSFUNC_FAIL)", _KIN_START),
        ("KIN_MEM_NULL", "KINSOL was called without its memory (a CasADi internal error)",
         "use plugin='newton'"),
        ("KIN_MEM_FAIL", "KINSOL could not allocate memory", "free memory"),
        ("KIN_ILL_INPUT", "KINSOL rejected an input (an option or the start)",
         "check the rootfinder options and the start"),
        ("KIN_NO_MALLOC", "KINSOL was called before its memory was set up (a CasADi "
         "internal error)", "use plugin='newton'"),
    ),
}

_SIM = "SimOptions"
_HEADS = ("keep the strokes away from the heads (a larger lam_min, a start farther from "
          "them) or start from another point")
_RHS = "the forces (the right-hand side)"

#: CVODES's flags that its forward integration (``CVode``: the strokes, cycles and
#: their sensitivities, with quadratures) returns through CasADi's integrators.
CVODES: dict = _table(
    Cause.INTEGRATOR_FAILURE,
    ("CV_TOO_MUCH_WORK", "CVODES took its max_num_steps steps without reaching the end of "
     "the interval (a stiff stretch such as a bounce near a head, or a horizon far too "
     "long)", f"raise max_num_steps ({_SIM}), narrow [lam_min, lam_max], or try "
     "method='bdf'"),
    ("CV_TOO_MUCH_ACC", "CVODES could not meet rtol and atol: they ask for more accuracy "
     "than double precision gives", f"loosen rtol or atol ({_SIM})"),
    ("CV_ERR_FAILURE", "CVODES's local error test failed again and again, or at its "
     "smallest step (a discontinuity or a singularity of the forces, e.g. at a head)",
     f"loosen rtol or atol ({_SIM}), or " + _HEADS),
    ("CV_CONV_FAILURE", "CVODES's corrector iteration failed to converge again and again, "
     "or at its smallest step (e.g. functional iteration, method='adams', on a stiff "
     "stretch)", f"try method='bdf' (Newton iteration) or loosen rtol or atol ({_SIM})"),
    ("CV_LINIT_FAIL", "the linear solver of CVODES's Newton iteration could not be "
     "initialized", "try method='adams' (no linear solver)"),
    ("CV_LSETUP_FAIL", "setting up the linear solver of CVODES's Newton iteration failed "
     "(a Jacobian with NaN or Inf, or one that cannot be factorized)",
     "try method='adams', or " + _HEADS),
    ("CV_LSOLVE_FAIL", "the linear solve of CVODES's Newton iteration failed",
     "try method='adams', or " + _HEADS),
    ("CV_RHSFUNC_FAIL", f"{_RHS} failed in a way CVODES cannot recover from", _HEADS),
    ("CV_FIRST_RHSFUNC_ERR", f"{_RHS} failed (NaN or Inf) at its first call: the start "
     "lies where the forces are undefined (at or beyond a head)",
     "check the start (x0, x_l) and the parameters"),
    ("CV_REPTD_RHSFUNC_ERR", f"{_RHS} failed (NaN or Inf) again and again after CVODES "
     "shortened its step: the state ran where the forces are undefined (past a head)",
     _HEADS),
    ("CV_UNREC_RHSFUNC_ERR", f"{_RHS} failed and CVODES could not recover by shortening "
     "its step", _HEADS),
    ("CV_QRHSFUNC_FAIL", "a quadrature (an energy integral) failed in a way CVODES cannot "
     "recover from", _HEADS),
    ("CV_FIRST_QRHSFUNC_ERR", "a quadrature (an energy integral) failed (NaN or Inf) at "
     "its first call", "check the start (x0, x_l) and the parameters"),
    ("CV_REPTD_QRHSFUNC_ERR", "a quadrature (an energy integral) failed again and again "
     "after CVODES shortened its step", _HEADS),
    ("CV_UNREC_QRHSFUNC_ERR", "a quadrature (an energy integral) failed and CVODES could "
     "not recover by shortening its step", _HEADS),
    ("CV_MEM_FAIL", "CVODES could not allocate memory",
     "free memory, or integrate fewer strokes at once (simulate_many)"),
    ("CV_ILL_INPUT", "CVODES rejected an input (a tolerance, a step size or an output "
     "time it cannot reach)", f"check {_SIM} and that the horizon is positive"),
    ("CV_TOO_CLOSE", "the start and end times of an integration are too close for CVODES "
     "to take a step (a horizon of a few ulps)", "check the horizon (a stroke time of "
     "zero?) or " + _START),
    # SUNDIALS names no flag of some failures: CasADi's message then reads "NONE"
    ("NONE", "CVODES stopped with a flag its library does not name", _START),
)

_CV_FLAG = re.compile(r"CV_[A-Z_]+")


def ipopt_status(return_status: str, detail: str = "") -> tuple[Cause, str]:
    """IPOPT's return status as ``(cause, sentence)``.

    Parameters
    ----------
    return_status : str
        The ``return_status`` of ``nlpsol``'s (or ``Opti``'s) stats.
    detail : str, optional
        Text to follow the status in the sentence (e.g. ``" after 12 iterations"``).

    Returns
    -------
    cause : Cause
        :data:`IPOPT`'s cause; ``Cause.SOLVER_FAILURE`` for a status it does not list
        (CasADi's ``"Unset"``/``"Unknown"``, an empty or missing one).
    sentence : str
        ``"IPOPT returned <status><detail>: <what happened>; <what to try>"``.
    """
    status = str(return_status or "")
    code = IPOPT.get(status)
    if code is None:
        shown = status if status.strip() else "no status"
        return Cause.SOLVER_FAILURE, (f"IPOPT returned {shown}{detail}: a status this "
                                      "package does not know (CasADi sets 'Unset' when "
                                      f"IPOPT never ran); {_START}")
    return code.cause, f"IPOPT returned {status}{detail}: {code.what}; {code.fix}"


def collocation_status(return_status: str, residual: float, bound: float,
                       detail: str = "") -> tuple[Cause, str]:
    """:func:`ipopt_status` of a collocation NLP that is solved only when its status is
    a success and its residual ``<= bound``: a success with a larger residual is
    ``Cause.SOLVER_FAILURE`` (IPOPT's tolerances held, the collocation equations not)."""
    cause, sentence = ipopt_status(return_status, f" (collocation residual {residual:.3g})"
                                   + detail)
    if cause is Cause.CONVERGED and not residual <= bound:
        return Cause.SOLVER_FAILURE, (
            f"IPOPT returned {return_status} (collocation residual {residual:.3g}){detail}, "
            f"but the collocation equations hold only to {residual:.3g} > {bound:g}: its "
            "tolerances were met and the equations were not; try another n_mesh or "
            + _START)
    return cause, sentence


def rootfinder_status(stats: dict, max_iter: int, plugin: str | None = None
                      ) -> tuple[Cause, str]:
    """A CasADi ``rootfinder``'s outcome as ``(cause, sentence)``.

    Parameters
    ----------
    stats : dict
        The rootfinder's ``stats()`` after the call: ``success``,
        ``return_status``, and for newton ``iter_count``.
    max_iter : int
        The ``max_iter`` the rootfinder was given.
    plugin : {"newton", "kinsol"}, optional
        The plugin; default: told from ``stats`` (kinsol's statuses are KINSOL's
        flags, and it reports no ``iter_count``).

    Returns
    -------
    cause : Cause
        ``Cause.CONVERGED`` when ``stats["success"]``; else :data:`NEWTON`'s or
        :data:`KINSOL`'s cause (newton: an empty status at the iteration limit is
        ``Cause.MAX_ITERATIONS``, below it a failed line search).
    sentence : str
        ``"the <plugin> rootfinder returned <status> after i of max_iter
        iterations: <what happened>; <what to try>"``, never with an empty status.
    """
    status = str(stats.get("return_status") or "")
    success = bool(stats.get("success", False))
    if plugin is None:
        plugin = "kinsol" if status.startswith("KIN_") or status == "NONE" or (
            "iter_count" not in stats and status not in NEWTON) else "newton"
    if plugin == "kinsol":
        code = KINSOL.get(status)
        if code is None or (code.cause is Cause.CONVERGED) != success:
            if success:
                code = KINSOL["KIN_SUCCESS"]
            elif stats.get("unified_return_status") == "SOLVER_RET_LIMITED":
                code = KINSOL["KIN_MAXITER_REACHED"]
            else:
                code = Code(status, Cause.SOLVER_FAILURE, "KINSOL failed with a flag this "
                            "package does not know", _KIN_START)
        shown = code.name or "no status"
        return code.cause, f"the kinsol rootfinder returned {shown}: {code.what}; {code.fix}"
    iters = int(stats.get("iter_count", 0))
    if success:
        code = NEWTON["success"]
    elif status == "max_iteration_reached" or iters >= max_iter or \
            stats.get("unified_return_status") == "SOLVER_RET_LIMITED":
        code = NEWTON["max_iteration_reached"]
    else:
        # newton sets no status when its line search fails, and a status from an
        # earlier call of the same rootfinder can linger: success is what counts
        code = NEWTON[""]
    shown = f"'{status}'" if status else "an empty return_status"
    if status and status != code.name:
        shown += " (left from an earlier call)" if not code.name else f" ({code.name})"
    return code.cause, (f"the newton rootfinder returned {shown} after {iters} of "
                        f"{max_iter} iterations: {code.what}; {code.fix}")


def cvodes_flag(flag: str) -> tuple[Cause, str]:
    """CVODES's failure flag as ``(Cause.INTEGRATOR_FAILURE, sentence)``.

    Parameters
    ----------
    flag : str
        The flag (``"CV_TOO_MUCH_WORK"``), or a text that holds one: an
        ``IntegrationError``'s reason, CasADi's error message.

    Returns
    -------
    cause : Cause
        ``Cause.INTEGRATOR_FAILURE``.
    sentence : str
        ``"CVODES returned <flag>: <what happened>; <what to try>"``.
    """
    text = str(flag)
    m = _CV_FLAG.search(text)
    name = m.group(0) if m else ("NONE" if "NONE" in text else "")
    code = CVODES.get(name)
    if code is None:
        shown = name or (text.strip().splitlines()[-1] if text.strip() else "no flag")
        return Cause.INTEGRATOR_FAILURE, (f"CVODES returned {shown}: a failure this package "
                                          f"does not expect from its integrators; {_START}")
    return code.cause, f"CVODES returned {name}: {code.what}; {code.fix}"
