"""Publication figures in one style (matplotlib, object API, no pyplot state).

- :mod:`~optnav.figures.style`: the paper style, sizes, palette, :func:`new_figure`, the one :func:`save`, :func:`label`;
- :mod:`~optnav.figures.sweeps`: figures of a sweep table (metric vs parameter, heat map, box per method);
- :mod:`~optnav.figures.tune`: figures of a tuning study (history, Pareto front, importances, slices);
- :mod:`~optnav.figures.runs`: figures of runs (field + route + driven paths, lateral error along the path);
- :mod:`~optnav.figures.paper`: the paper's composite Figures 11–13.
"""

from optnav.figures.paper import row_figure, trial_figures
from optnav.figures.runs import lateral_error_along_path, mean_curve, plot_run, route_lateral_errors, trajectories
from optnav.figures.style import COLUMN_WIDTH, MARKERS, PAGE_WIDTH, PALETTE, PNG_DPI, label, new_figure, paper_style, save
from optnav.figures.sweeps import box_per_method, heatmap, metric_column, metric_vs_param
from optnav.figures.tune import optimisation_history, param_importances, pareto_front, slice_plots

__all__ = [
    "COLUMN_WIDTH",
    "MARKERS",
    "PAGE_WIDTH",
    "PALETTE",
    "PNG_DPI",
    "box_per_method",
    "heatmap",
    "label",
    "lateral_error_along_path",
    "mean_curve",
    "metric_column",
    "metric_vs_param",
    "new_figure",
    "optimisation_history",
    "paper_style",
    "param_importances",
    "pareto_front",
    "plot_run",
    "route_lateral_errors",
    "row_figure",
    "save",
    "slice_plots",
    "trajectories",
    "trial_figures",
]
