#!/usr/bin/env python3
"""CPU time of one batch episode, per team (the cost the sweep multiplies).

    python bench/episode_cpu.py                       # after `source scripts/env.sh`
    python bench/episode_cpu.py --runs 5 --repeats 5 --teams 10h10r --models ect
    python bench/episode_cpu.py --teams 10h10r --config big.yaml   # e.g. team: {humans: 50, robots: 50}

Runs ``mhmr_lab.episode.run_episode`` in this process for every model and
runs 0..R-1, ``--repeats`` times, and prints per team the median (and each
repeat's) CPU time per episode. CPU time (``time.process_time``) rather than
wall time, so that other work on the machine disturbs it little. Configs are
loaded outside the timed part.
"""
from __future__ import annotations

import argparse
import statistics
import time

from mhmr_lab.episode import run_episode
from mhmr_common.config import load_config


def _csv(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def main(argv: list[str] | None = None) -> int:
    experiment = load_config("2h2r", "notrust")["experiment"]
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3, help="runs 0..R-1 of every model (default 3)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats; the median is reported (default 3)")
    parser.add_argument("--teams", type=_csv, default=list(experiment["teams"]))
    parser.add_argument("--models", type=_csv, default=list(experiment["models"]))
    parser.add_argument("--seed", type=int, default=int(experiment["seed"]))
    parser.add_argument("--config", default=None, help="YAML file overriding any default of config/ (as for mhmr)")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.repeats < 1:
        parser.error("--runs and --repeats must be >= 1")

    print(f"CPU time per episode: {len(args.models)} models x runs 0..{args.runs - 1}, "
          f"median of {args.repeats} repeats")
    for team in args.teams:
        cfgs = [load_config(team, model, args.config) for model in args.models]
        per_episode = []
        for _ in range(args.repeats):
            start = time.process_time()
            for cfg in cfgs:
                for run in range(args.runs):
                    run_episode(cfg, args.seed, run)
            per_episode.append((time.process_time() - start) / (len(cfgs) * args.runs))
        shown = ", ".join(f"{t * 1000:.1f}" for t in per_episode)
        label = team if args.config is None else f"{team}+{args.config}"
        print(f"{label:<8} {statistics.median(per_episode) * 1000:7.1f} ms/episode   (repeats: {shown})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
