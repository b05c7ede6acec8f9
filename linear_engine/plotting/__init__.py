"""Figures, and nothing else: each function takes results and writes one file.

A figure takes what was computed (a :class:`~linear_engine.stroke.SimResult`,
:class:`~linear_engine.results.SolveResult` runs, a
:class:`~linear_engine.comparison.Comparison`, the curves of
:func:`~linear_engine.reference.lam_star_curves`, a sweep's rows) and never
runs a solver or an integration itself: the caller does (``reproduce``, the
command line, your script). Each writes its file through
:func:`linear_engine.io.atomic_write` to the path
:func:`linear_engine.io.figure_path` resolves, and returns that path.

Modules: :mod:`~.style` (sizes, colours, saving), :mod:`~.convergence`,
:mod:`~.paper` (Figs. 2 and 3), :mod:`~.stroke` (one stroke with its force
terms), :mod:`~.lam_star` (``lam*(x_m)``), :mod:`~.sweep_maps`, :mod:`~.cycle` (one periodic cycle), :mod:`~.sensitivity` (tornado charts),
:mod:`~.optimization` (objective history, optimal generator force) and :mod:`~.study`
(performance and data profiles, work-precision diagrams of the solver study).
``import linear_engine`` does not import this package (nor matplotlib).
"""
from ..io import FORMATS
from .convergence import convergence_figure
from .cycle import cycle_figure
from .lam_star import lam_star_figure
from .optimization import history_figure, optimal_load_figure
from .paper import fig2_figure, fig3_figure
from .sensitivity import tornado_figure, tornado_figures
from .stroke import stroke_figure
from .study import (data_profile_figure, fd_error_figure, performance_figure, profile_figures,
                    work_precision_figure)
from .sweep_maps import sweep_figures, sweep_map_figure, sweep_slice

__all__ = ["FORMATS", "convergence_figure", "cycle_figure", "fig2_figure", "fig3_figure", "stroke_figure",
           "lam_star_figure", "sweep_map_figure", "sweep_figures", "sweep_slice",
           "performance_figure", "data_profile_figure", "profile_figures", "work_precision_figure",
           "fd_error_figure", "tornado_figure", "tornado_figures", "history_figure",
           "optimal_load_figure"]
