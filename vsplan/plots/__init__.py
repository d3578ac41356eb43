"""matplotlib figures: plans (`plan`), closed-loop runs (`runs`), the paper's figures (`paper`),
Drake diagrams (`diagram`), on 3D primitives in F_des (`drawing`). Every function returns a
`matplotlib.figure.Figure` or draws on the axes it is given; nothing here uses pyplot's global
state, so callers save with `fig.savefig(...)` and notebooks show a Figure as a cell's value."""

from vsplan.plots.diagram import diagram_edges, draw_diagram
from vsplan.plots.paper import degree_comparison, fig1, fig3, simulated_fig2
from vsplan.plots.plan import plan_title, plot_image, plot_plan, plot_scene
from vsplan.plots.runs import Run, load_run, plot_run_image, plot_runs, plot_runs_scene, plot_runs_time_series

__all__ = ["Run", "degree_comparison", "diagram_edges", "draw_diagram", "fig1", "fig3", "load_run",
           "plan_title", "plot_image", "plot_plan", "plot_run_image", "plot_scene", "plot_runs", "plot_runs_scene",
           "plot_runs_time_series", "simulated_fig2"]
