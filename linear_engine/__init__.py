"""linear_engine: the kickback bore scale of a free-piston linear generator.

The public API lives here::

    import linear_engine as le
    p = le.EngineParams.from_preset("paper-eq3")
    s = le.simulate(p, lam=1.04)
    r = le.solve(p, method="newton", lam0=1.0, tol=1e-10)
    t = le.sweep(p, {"x_m": [0.026, 0.03, 0.034]}, out="map.csv")
"""
from . import collection, reference
from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError
from .results import Iterate, SolveResult
from .limits import IntegrationError
from .stroke import SimOptions, SimResult, simulate
from .solvers import METHODS, options_of, solve
from .sweep import SweepTable, parse_grid, read_sweep, sweep
from .sweep import to_array as sweep_to_array
from .xmax import XmaxEvaluator, xmax_function

__all__ = ["EngineParams", "ParameterError", "PRESETS", "DEFAULT_PRESET", "simulate",
           "SimOptions", "SimResult", "IntegrationError", "solve", "METHODS", "options_of",
           "SolveResult", "Iterate", "xmax_function", "XmaxEvaluator", "reference",
           "sweep", "SweepTable", "parse_grid", "read_sweep", "sweep_to_array"]
__version__ = "0.1.0"
