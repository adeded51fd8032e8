"""Figures of a sweep and of one episode (PNG, no display needed).

Figures are built on ``matplotlib.figure.Figure`` with the Agg canvas, never
through pyplot, so nothing here touches a global backend or opens a window.
Colours are the Okabe-Ito palette (colour-blind safe). Every function writes
one PNG of a fixed size (figure inches x DPI) and returns its path.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mhmr_common.protocol import ATTRIBUTES, AgentSpec, Poi

from .stats import METRIC_UNITS

DPI = 120
BAR_FIGSIZE = (8.0, 4.5)
TRUST_PANEL_SIZE = (8.0, 3.0)      # width, height per panel
TRAJECTORY_FIGSIZE = (7.0, 7.0)

#: Okabe & Ito (2008), without black first so the 7 trust models get 7 hues.
OKABE_ITO: tuple[str, ...] = ("#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7", "#000000")
KIND_COLORS: dict[str, str] = {"human": "#E69F00", "uav": "#0072B2", "ugv": "#009E73"}
ATTRIBUTE_MARKERS: dict[str, str] = {"survivor": "o", "hazard": "^", "resource": "s"}
LINE_STYLES: tuple[str, ...] = ("-", "--", ":", "-.")


def _new_figure(size: tuple[float, float]) -> Figure:
    figure = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI, format="png")
    return path


def _style(index: int) -> tuple[str, str]:
    """Colour and line style of series ``index``: hues first, then dashes."""
    return OKABE_ITO[index % len(OKABE_ITO)], LINE_STYLES[(index // len(OKABE_ITO)) % len(LINE_STYLES)]


def metric_label(metric: str) -> str:
    unit = METRIC_UNITS.get(metric)
    name = metric.replace("_", " ")
    return f"{name} ({unit})" if unit else name


# --------------------------------------------------------------------------- sweep

def plot_metric_bars(summary: list[dict], metric: str, path: str | Path, title: str | None = None) -> Path:
    """Grouped bars: one group per team, one bar per model, CI half-width as error bars."""
    teams = list(dict.fromkeys(row["team"] for row in summary))
    models = list(dict.fromkeys(row["model"] for row in summary))
    by_key = {(row["team"], row["model"]): row for row in summary}
    figure = _new_figure(BAR_FIGSIZE)
    axes = figure.add_subplot()
    width = 0.8 / max(len(models), 1)
    centres = np.arange(len(teams), dtype=float)
    for i, model in enumerate(models):
        means, errors = [], []
        for team in teams:
            row = by_key.get((team, model), {})
            mean = float(row.get(f"{metric}_mean", math.nan))
            half = float(row.get(f"{metric}_ci_half", math.nan))
            means.append(0.0 if math.isnan(mean) else mean)
            errors.append(0.0 if math.isnan(half) or math.isnan(mean) else half)
        offsets = centres - 0.4 + width * (i + 0.5)
        axes.bar(offsets, means, width=width * 0.95, yerr=errors, capsize=3, label=model,
                 color=OKABE_ITO[i % len(OKABE_ITO)], edgecolor="black", linewidth=0.5,
                 error_kw={"elinewidth": 1.0, "ecolor": "black"})
    axes.set_xticks(centres, teams)
    axes.set_xlabel("team")
    axes.set_ylabel(metric_label(metric))
    axes.set_title(title or f"{metric.replace('_', ' ')} by team and trust model (mean ± CI)")
    axes.grid(axis="y", alpha=0.3)
    axes.set_axisbelow(True)
    if models:
        axes.legend(title="trust model", fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(figure, path)


# --------------------------------------------------------------------------- one episode

def plot_trust_over_time(trust_trace: np.ndarray, agent_names: Sequence[str], path: str | Path,
                         facets: dict[str, np.ndarray] | None = None, title: str | None = None) -> Path:
    """Pooled task-independent trust per agent over the episode (steps, n_agents),
    plus one panel per facet (e.g. ECT competence / reliability / adaptability)."""
    panels = [("pooled trust", np.asarray(trust_trace, dtype=float))]
    for name, values in (facets or {}).items():
        panels.append((name, np.asarray(values, dtype=float)))
    for name, values in panels:
        if values.ndim != 2 or values.shape[1] != len(agent_names):
            raise ValueError(f"plot_trust_over_time: '{name}' must have shape (steps, {len(agent_names)}) "
                             f"(got {values.shape})")
    width, height = TRUST_PANEL_SIZE
    figure = _new_figure((width, height * len(panels)))
    axes_list = figure.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for axes, (name, values) in zip(axes_list, panels):
        steps = np.arange(values.shape[0])
        for i, agent in enumerate(agent_names):
            colour, style = _style(i)
            axes.plot(steps, values[:, i], color=colour, linestyle=style, linewidth=1.2, label=agent)
        axes.set_ylabel(f"{name} [0, 1]")
        axes.set_ylim(-0.02, 1.02)
        axes.grid(alpha=0.3)
    axes_list[-1].set_xlabel("step (1 step = 1 s of sim time)")
    axes_list[0].set_title(title or "Trust over the episode")
    axes_list[0].legend(fontsize="x-small", ncols=max(1, math.ceil(len(agent_names) / 10)),
                        loc="center left", bbox_to_anchor=(1.01, 0.5), title="agent")
    return _save(figure, path)


def plot_trust_dynamics(traces: Sequence[tuple[str, np.ndarray]], agent_names: Sequence[str], path: str | Path,
                        title: str | None = None, columns: int = 2) -> Path:
    """One panel per model, side by side: pooled task-independent trust per
    agent over the same episode (same run, same world), ``(steps, n_agents)``
    per model. The y axis is shared, so flat and moving trust read at a glance."""
    if not traces:
        raise ValueError("plot_trust_dynamics: no model to plot")
    for model, values in traces:
        values = np.asarray(values)
        if values.ndim != 2 or values.shape[1] != len(agent_names):
            raise ValueError(f"plot_trust_dynamics: trust of '{model}' must have shape (steps, {len(agent_names)}) "
                             f"(got {values.shape})")
    columns = max(1, min(columns, len(traces)))
    rows = math.ceil(len(traces) / columns)
    width, height = TRUST_PANEL_SIZE
    figure = _new_figure((width * columns * 0.75, height * rows))
    grid = figure.subplots(rows, columns, sharey=True, squeeze=False)
    for k, axes in enumerate(grid.ravel()):
        if k >= len(traces):
            axes.set_visible(False)
            continue
        model, values = traces[k]
        values = np.asarray(values, dtype=float)
        steps = np.arange(values.shape[0])
        for i, agent in enumerate(agent_names):
            colour, style = _style(i)
            axes.plot(steps, values[:, i], color=colour, linestyle=style, linewidth=1.0, label=agent)
        change = float(np.mean(values[-1] - values[0])) if len(values) else math.nan
        axes.set_title(f"{model} (mean change {change:+.3f})", fontsize="medium")
        axes.set_ylim(-0.02, 1.02)
        axes.grid(alpha=0.3)
        if k % columns == 0:
            axes.set_ylabel("pooled trust [0, 1]")
        if k >= len(traces) - columns:
            axes.set_xlabel("step")
    handles, labels = grid[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, fontsize="x-small", loc="outside right center", title="agent",
                  ncols=max(1, math.ceil(len(agent_names) / 12)))
    figure.suptitle(title or "Pooled trust over the same episode, every model")
    return _save(figure, path)


def plot_trajectories(trajectories: np.ndarray, agent_specs: Sequence[AgentSpec], pois: Sequence[Poi],
                      obstacles: np.ndarray | None, map_size_m: float, path: str | Path,
                      title: str | None = None) -> Path:
    """Agent paths (steps+1, n_agents, 2) over the obstacle grid (rows = y cells,
    cols = x cells), coloured by kind; POIs marked by attribute, filled when done."""
    paths = np.asarray(trajectories, dtype=float)
    if paths.ndim != 3 or paths.shape[1] != len(agent_specs) or paths.shape[2] != 2:
        raise ValueError(f"plot_trajectories: trajectories must have shape (steps+1, {len(agent_specs)}, 2) "
                         f"(got {paths.shape})")
    figure = _new_figure(TRAJECTORY_FIGSIZE)
    axes = figure.add_subplot()
    if obstacles is not None:
        grid = np.asarray(obstacles, dtype=float)
        axes.imshow(grid, cmap="Greys", vmin=0.0, vmax=1.6, origin="lower", extent=(0, map_size_m, 0, map_size_m),
                    interpolation="nearest")
    for i, spec in enumerate(agent_specs):
        colour = KIND_COLORS.get(spec.kind, OKABE_ITO[i % len(OKABE_ITO)])
        axes.plot(paths[:, i, 0], paths[:, i, 1], color=colour, linewidth=1.0, alpha=0.85)
        axes.plot(paths[0, i, 0], paths[0, i, 1], marker="o", markersize=4, color=colour)
        axes.plot(paths[-1, i, 0], paths[-1, i, 1], marker="X", markersize=6, color=colour, markeredgecolor="black",
                  markeredgewidth=0.5)
    for poi in pois:
        marker = ATTRIBUTE_MARKERS[ATTRIBUTES[poi.attribute]]
        axes.scatter([poi.x], [poi.y], marker=marker, s=40 + 25 * poi.complexity, linewidths=1.2,
                     facecolors="#CC79A7" if poi.done else "none", edgecolors="#CC79A7", zorder=3)
    kinds = list(dict.fromkeys(spec.kind for spec in agent_specs))
    handles = [Line2D([], [], color=KIND_COLORS.get(kind, "black"), label=kind) for kind in kinds]
    handles += [Line2D([], [], linestyle="none", marker=ATTRIBUTE_MARKERS[a], markerfacecolor="none",
                       markeredgecolor="#CC79A7", label=a) for a in ATTRIBUTES]
    handles += [Line2D([], [], linestyle="none", marker="o", color="#CC79A7", label="done (filled)"),
                Line2D([], [], linestyle="none", marker="X", color="gray", label="end pose")]
    axes.legend(handles=handles, fontsize="small", loc="upper right", framealpha=0.85)
    axes.set_xlim(0, map_size_m)
    axes.set_ylim(0, map_size_m)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m, map frame)")
    axes.set_ylabel("y (m, map frame)")
    axes.set_title(title or "Agent trajectories")
    return _save(figure, path)
