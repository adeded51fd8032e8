#!/usr/bin/env python3
"""Time the batch engine on the paper's sweep (all models x teams x runs).

    python bench/batch_sweep.py                      # the full default sweep (after `source scripts/env.sh`)
    python bench/batch_sweep.py --runs 10 --teams 2h2r,5h5r --jobs 2

For every team it runs ``mhmr_lab.batch.run_sweep`` over all the
experiment's models (figures and progress bar off, output to a temporary
folder) twice: with ``--jobs`` workers (default: all cores) and with one, and
prints per team and in total the wall time, episodes/s, agent-steps/s (the sum
over episodes of agents x steps used) and the parallel speed-up (serial wall
time / parallel wall time). It also checks that both give the same rows.
``--no-serial`` skips the one-worker pass. Numbers depend on the machine's load:
the header prints the load average, so a busy machine shows.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from mhmr_lab.batch import run_sweep
from mhmr_common.config import ConfigError, load_config


@dataclass
class Timing:
    wall_s: float
    episodes: int
    agent_steps: int
    rows: list[dict]

    @property
    def episodes_per_s(self) -> float:
        return self.episodes / self.wall_s

    @property
    def agent_steps_per_s(self) -> float:
        return self.agent_steps / self.wall_s


def time_sweep(models: list[str], team: str, runs: int, seed: int, jobs: int) -> Timing:
    """One run_sweep of ``team`` (all ``models``), timed on the wall clock."""
    cfg = load_config(team, models[0])
    n_agents = int(cfg["team"]["humans"]) + int(cfg["team"]["robots"])
    with tempfile.TemporaryDirectory(prefix="mhmr-bench-") as out:
        start = time.perf_counter()
        rows = run_sweep(models, [team], runs, seed, Path(out), jobs, progress=False, figures=False)
        wall = time.perf_counter() - start
    agent_steps = sum(n_agents * int(row["steps"]) for row in rows)
    return Timing(wall, len(rows), agent_steps, rows)


def _csv(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def main(argv: list[str] | None = None) -> int:
    experiment = load_config("2h2r", "notrust")["experiment"]
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=int(experiment["runs"]),
                        help=f"runs per (model, team) (default {experiment['runs']}, the experiment's)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="worker processes of the parallel pass (default: all cores)")
    parser.add_argument("--teams", type=_csv, default=list(experiment["teams"]),
                        help=f"comma-separated teams (default {','.join(experiment['teams'])})")
    parser.add_argument("--models", type=_csv, default=list(experiment["models"]),
                        help="comma-separated models (default: all of the experiment's)")
    parser.add_argument("--seed", type=int, default=int(experiment["seed"]))
    parser.add_argument("--no-serial", action="store_true", help="skip the jobs=1 pass (no speed-up ratio)")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.jobs < 1:
        parser.error("--runs and --jobs must be >= 1")
    try:
        for team in args.teams:
            for model in args.models:
                load_config(team, model)
    except ConfigError as exc:
        parser.error(str(exc))

    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"batch sweep: {len(args.models)} models x {len(args.teams)} teams x {args.runs} runs, seed {args.seed}; "
          f"{os.cpu_count()} cores, load average {load}")
    header = f"{'team':<8} {'jobs':>4} {'episodes':>8} {'wall s':>8} {'episodes/s':>10} {'agent-steps/s':>13}"
    print(header + ("" if args.no_serial else f" {'speed-up':>8}"))
    totals: dict[int, list[Timing]] = {}
    identical = True
    for team in args.teams:
        passes = [args.jobs] if args.no_serial else [args.jobs, 1]
        timings = {jobs: time_sweep(args.models, team, args.runs, args.seed, jobs) for jobs in passes}
        for jobs in passes:
            t = timings[jobs]
            totals.setdefault(jobs, []).append(t)
            line = (f"{team:<8} {jobs:>4} {t.episodes:>8} {t.wall_s:>8.2f} {t.episodes_per_s:>10.2f} "
                    f"{t.agent_steps_per_s:>13.0f}")
            if jobs == 1 and not args.no_serial:
                line += f" {t.wall_s / timings[args.jobs].wall_s:>7.2f}x"
            print(line, flush=True)
        # repr: exact for floats, and NaN (a metric with nothing to measure) equals itself
        if not args.no_serial and repr(timings[1].rows) != repr(timings[args.jobs].rows):
            identical = False
    for jobs, parts in totals.items():
        total = Timing(sum(t.wall_s for t in parts), sum(t.episodes for t in parts),
                       sum(t.agent_steps for t in parts), [])
        line = (f"{'total':<8} {jobs:>4} {total.episodes:>8} {total.wall_s:>8.2f} {total.episodes_per_s:>10.2f} "
                f"{total.agent_steps_per_s:>13.0f}")
        if jobs == 1 and not args.no_serial:
            line += f" {total.wall_s / sum(t.wall_s for t in totals[args.jobs]):>7.2f}x"
        print(line)
    if not args.no_serial:
        print(f"jobs={args.jobs} and jobs=1 rows identical: {'yes' if identical else 'NO'}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
