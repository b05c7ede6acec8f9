"""linear_engine: the kickback bore scale of a free-piston linear generator.

The public API lives here::

    import linear_engine as le
    p = le.EngineParams.from_preset("paper-eq3")
    s = le.simulate(p, lam=1.04)
    r = le.solve(p, method="newton", lam0=1.0, tol=1e-10)
    t = le.sweep(p, {"x_m": [0.026, 0.03, 0.034]}, out="map.csv")
    c = le.solve_cycle(p, free="c_e")          # the periodic cycle: lam and c_e
"""
from . import collection, reference
from .batch import simulate_many, solve_many
from .comparison import Comparison, compare
from .cycle import CycleFailure, CycleIterate, CycleResult, CycleRun, simulate_cycle
from .cycle_batch import simulate_cycle_many, solve_cycle_many
from .cycle_solvers import CYCLE_METHODS, OPERATING_METHODS, operating_point, solve_cycle
from .limits import IntegrationError, SimulationError
from .optimal_control import OptimalLoadResult, load_gain_curve, optimal_load
from .optimization import OptimizationResult, optimize
from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError
from .results import Cause, Iterate, SolveResult
from .sensitivities import Sensitivity, sensitivity
from .solvers import METHODS, options_of, solve
from .stroke import SimOptions, SimResult, simulate
from .sweeps import SweepTable, parse_grid, read_sweep, sweep
from .sweeps import to_array as sweep_to_array
from .xmax import XmaxEvaluator, xmax_function

__all__ = ["EngineParams", "ParameterError", "PRESETS", "DEFAULT_PRESET",
           "simulate", "SimOptions", "SimResult", "SimulationError", "IntegrationError",
           "simulate_many",
           "solve", "METHODS", "options_of", "SolveResult", "Cause", "Iterate", "solve_many",
           "compare", "Comparison", "xmax_function", "XmaxEvaluator", "reference", "collection",
           "sweep", "SweepTable", "parse_grid", "read_sweep", "sweep_to_array",
           "simulate_cycle", "solve_cycle", "operating_point", "simulate_cycle_many",
           "solve_cycle_many", "CycleResult", "CycleRun",
           "CycleIterate", "CycleFailure", "CYCLE_METHODS", "OPERATING_METHODS",
           "sensitivity", "Sensitivity", "optimize", "OptimizationResult",
           "optimal_load", "OptimalLoadResult", "load_gain_curve"]
__version__ = "0.2.0"
