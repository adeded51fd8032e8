#!/usr/bin/env python3
"""Soak a team: many consecutive episodes on one set of processes, memory per
process after the first and after the last, and episodes per second.

``--episodes N`` episodes are measured: memory is read from /proc
(``mhmr_bringup.procmem``) right after episode 1 ("start": imports, discovery
and the first episode's allocations are behind it) and right after episode N
("end"). The team runs one episode more than that, because after its last
episode the world stops every process and a sample taken then would race the
teardown; the extra episode is not in the table but is in the timings.

    source scripts/env.sh && python bench/soak.py [--team 10h10r] [--model ect]
        [--episodes 20] [--layout process] [--seed 20] [--out memory.txt]

It prints the table (PSS, USS, RSS per process: start MB, end MB, growth MB),
the largest RSS growth, and wall time, episodes/s and steps/s, both over the
whole run and over the measured episodes 2..N (no start-up). Exit code 1 if a
process died or one is still running after the team stopped.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from mhmr_bringup.orchestrator import Team, TeamError
from mhmr_bringup.procmem import format_table, growth_mb, pids_with_argument, sample_team
from mhmr_common.config import ConfigError, load_config
from mhmr_common.team import build_team


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--team", default="10h10r")
    ap.add_argument("--model", default="ect")
    ap.add_argument("--episodes", type=int, default=20, help="measured episodes, >= 2 (default 20)")
    ap.add_argument("--layout", default="process", choices=("process", "single"))
    ap.add_argument("--seed", type=int, default=20, help="default 20, as test/test_soak.py")
    ap.add_argument("--run-dir", type=Path, default=None, help="default: a new temporary folder")
    ap.add_argument("--out", type=Path, default=None, help="also write the table here (default: RUN_DIR/memory.txt)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="give up after this many seconds (default 3600)")
    args = ap.parse_args(argv)
    if args.episodes < 2:
        ap.error("--episodes must be at least 2 (start and end are samples after different episodes)")
    try:
        cfg = load_config(args.team, args.model)
    except ConfigError as exc:
        ap.error(str(exc))

    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"soak: {args.team} ({len(build_team(cfg))} agents), model {args.model}, seed {args.seed}, "
          f"layout {args.layout}, {args.episodes} episodes (+1 to keep the processes up), "
          f"{os.cpu_count()} cores, load average {load}", flush=True)

    samples: dict[str, dict] = {}
    stamps: list[float] = []
    steps: list[float] = []
    t0 = time.monotonic()
    team = Team(cfg, args.seed, 0, args.episodes + 1, args.layout, run_dir=args.run_dir)
    try:
        with team:
            def on_episode(row: dict) -> None:
                stamps.append(time.monotonic())
                steps.append(float(row["steps"]))
                if len(stamps) == 1:
                    samples["start"] = sample_team(team)
                elif len(stamps) == args.episodes:
                    samples["end"] = sample_team(team)
                print(f"  episode {len(stamps):3d}: {row['steps']:.0f} steps, {stamps[-1] - t0:7.1f} s", flush=True)

            team.wait(timeout_s=args.timeout, on_episode=on_episode)
    except TeamError as exc:
        print(f"soak: {exc}{exc.log_tail}", file=sys.stderr)
        return 1
    wall = time.monotonic() - t0

    start, end = samples["start"], samples["end"]
    table = format_table(start, end, ("pss", "uss", "rss"))
    out = args.out or team.run_dir / "memory.txt"
    out.write_text(f"{args.team} {args.model} seed {args.seed} {args.layout} layout: after episode 1 -> "
                   f"after episode {args.episodes}\n{table}\n")
    print(f"\nmemory after episode 1 -> after episode {args.episodes} (MB = MiB; written to {out})\n{table}")

    growth = {n: g for n, g in growth_mb(start, end, "rss").items() if g is not None}
    if growth:
        worst = max(growth, key=growth.get)
        print(f"largest RSS growth: {worst} {growth[worst]:+.1f} MB over {args.episodes - 1} episodes")
    # episodes 2..N: from the end of episode 1 to the end of episode N
    measured_s = stamps[args.episodes - 1] - stamps[0]
    measured_steps = sum(steps[1:args.episodes])
    print(f"wall {wall:.1f} s for {len(stamps)} episodes ({sum(steps):.0f} steps): "
          f"{len(stamps) / wall:.3f} episodes/s, {sum(steps) / wall:.1f} steps/s")
    print(f"episodes 2..{args.episodes}: {measured_s:.1f} s, {(args.episodes - 1) / measured_s:.3f} episodes/s, "
          f"{measured_steps / measured_s:.1f} steps/s")
    print(f"load average now {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    code = 0
    gone = sorted({n for sample in (start, end) for n, mem in sample.items() if mem is None})
    if gone:
        print(f"soak: exited before the end sample: {', '.join(gone)}", file=sys.stderr)
        code = 1
    left = pids_with_argument(str(team.config_file))
    if left:
        print(f"soak: still running after the team stopped: pids {left}", file=sys.stderr)
        code = 1
    return code


if __name__ == "__main__":
    sys.exit(main())
