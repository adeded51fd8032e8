"""The batch engine: the paper's experiment in-process, in parallel over cores.

``run_sweep`` runs every (model, team, run) episode with ``episode.run_episode``
in a process pool, then writes ``per_run.csv``, ``summary.csv``,
``summary.md``, ``config.yaml`` and ``figures/*.png`` into the output folder.
Episode ``run`` r of every model uses the same world (same POIs, obstacles,
skills and start poses), so models are compared on common random numbers.
"""
from __future__ import annotations

import os
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from mhmr_common.config import ConfigError, dump, load_config

from .episode import EpisodeResult, run_episode


@dataclass(frozen=True)
class Cell:
    """One (model, team) cell of the sweep and the runs it holds."""

    model: str
    team: str
    runs: tuple[int, ...]


def resolve_cells(models: Iterable[str], teams: Iterable[str], runs: int, carry_q: bool) -> list[Cell]:
    """Jobs for the pool: one per episode, or one per cell when Q-tables carry
    over from run to run (those runs must then go in order)."""
    cells = []
    for team in teams:
        for model in models:
            if carry_q:
                cells.append(Cell(model, team, tuple(range(runs))))
            else:
                cells.extend(Cell(model, team, (r,)) for r in range(runs))
    return cells


def run_cell(cell: Cell, seed: int, overrides: dict | None) -> list[dict]:
    """Worker entry point: the metric rows of one job."""
    cfg = load_config(cell.team, cell.model, overrides)
    rows, q_tables = [], None
    for run in cell.runs:
        result = run_episode(cfg, seed, run, q_tables=q_tables)
        if cfg["agents"]["carry_q"]:
            q_tables = result.q_tables
        rows.append(result.row())
    return rows


def check_output_dir(out: Path) -> None:
    """Fail early, before any episode runs, if ``out`` cannot take results."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "figures").mkdir(exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"--out: cannot write to {out} ({exc.strerror or exc})") from None


def _write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Write via a temporary file and rename, so a crash never leaves half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def run_sweep(models: list[str], teams: list[str], runs: int, seed: int, out: Path, jobs: int,
              overrides: dict | None = None, progress: bool = True, figures: bool = True) -> list[dict]:
    """Run the sweep and write every output file. Returns the per-run rows."""
    from . import stats  # scipy only when a sweep runs

    # validate everything up front: a bad model/team/config must not cost a sweep
    base = {team: load_config(team, models[0], overrides) for team in teams}
    for team in teams:
        for model in models:
            load_config(team, model, overrides)
    experiment = base[teams[0]]["experiment"]
    carry_q = base[teams[0]]["agents"]["carry_q"]
    check_output_dir(out)

    cells = resolve_cells(models, teams, runs, carry_q)
    rows: list[dict] = []
    bar = _progress(total=len(models) * len(teams) * runs, enabled=progress)
    if jobs <= 1:
        for cell in cells:
            cell_rows = run_cell(cell, seed, overrides)
            rows.extend(cell_rows)
            bar.update(len(cell_rows))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_cell, cell, seed, overrides) for cell in cells]
            for future in as_completed(futures):
                cell_rows = future.result()
                rows.extend(cell_rows)
                bar.update(len(cell_rows))
    bar.close()
    order = {(t, m): i for i, (t, m) in enumerate((t, m) for t in teams for m in models)}
    rows.sort(key=lambda r: (order[(r["team"], r["model"])], r["run"]))

    baseline = experiment["baseline"] if experiment["baseline"] in models else models[0]
    summary = stats.summarize(rows, confidence=experiment["confidence"], baseline=baseline)
    _write_atomic(out / "per_run.csv", lambda p: stats.write_per_run_csv(rows, p))
    _write_atomic(out / "summary.csv", lambda p: stats.write_summary_csv(summary, p))
    _write_atomic(out / "summary.md", lambda p: stats.write_summary_markdown(summary, p))
    resolved = {"sweep": {"models": models, "teams": teams, "runs": runs, "seed": seed, "baseline": baseline},
                "overrides": overrides or {},
                "teams": {team: {**cfg, "trust": {**cfg["trust"], "model": None}} for team, cfg in base.items()}}
    _write_atomic(out / "config.yaml", lambda p: p.write_text(
        "# The exact resolved configuration of this sweep (trust.model varies by row).\n" + dump(resolved)))
    if figures:
        write_figures(rows, summary, models, teams, seed, out, overrides)
    return rows


def write_figures(rows: list[dict], summary: list[dict], models: list[str], teams: list[str], seed: int,
                  out: Path, overrides: dict | None) -> list[Path]:
    """Success rate and completion time with CI bars, and for one traced run
    (run 0 of the most elaborate model on the largest team) trust over time and
    the trajectory map. The traced run is re-run: episodes are deterministic."""
    from . import plots

    fig_dir = out / "figures"
    paths = [plots.plot_metric_bars(summary, "success_rate", fig_dir / "success_rate.png",
                                    title="Task success rate (mean, 95% CI)"),
             plots.plot_metric_bars(summary, "mean_completion_time_s", fig_dir / "completion_time.png",
                                    title="Average completion time (mean, 95% CI)")]
    model = "ect" if "ect" in models else models[-1]
    team = teams[-1]
    cfg = load_config(team, model, overrides)
    traced = run_episode(cfg, seed, 0, trace=True)
    names = [s.name for s in traced.specs]
    paths.append(plots.plot_trust_over_time(traced.trust_trace, names, fig_dir / f"trust_{model}_{team}_run0.png",
                                            facets=traced.facet_trace or None,
                                            title=f"Pooled trust over time: {model}, {team}, run 0"))
    paths.append(plots.plot_trajectories(traced.trajectories, list(traced.specs), list(traced.pois), traced.obstacles,
                                         cfg["world"]["map_size_m"], fig_dir / f"trajectories_{model}_{team}_run0.png",
                                         title=f"Trajectories: {model}, {team}, run 0"))
    return paths


def _progress(total: int, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, unit="episode", disable=not enabled, dynamic_ncols=True, desc="sweep")


def single_episode(team: str, model: str, seed: int, run: int, overrides: dict | None = None) -> EpisodeResult:
    return run_episode(load_config(team, model, overrides), seed, run)


def load_overrides(path: str | None) -> dict | None:
    """The ``--config`` file as a dict (validated later, with the defaults)."""
    if path is None:
        return None
    from mhmr_common.config import read_yaml
    return read_yaml(path, what="--config")


