"""``mhmr study run|status|report``: factorial studies from one spec file.

    mhmr study run config/studies/ect_ablation.yaml --out results/ablation [key=a,b ...] [runs=N] [seed=S]
    mhmr study status results/ablation
    mhmr study report results/ablation

Every bad input is a one-line error (exit 2) before the folder is touched.
"""
from __future__ import annotations

import os
from pathlib import Path

from mhmr_common.config import ConfigError

from . import argtypes


def add_parsers(sub) -> None:
    study = sub.add_parser("study", help="run a study spec (grid x variants x runs), resumably; status; report")
    verbs = study.add_subparsers(dest="study_command", required=True)
    run = verbs.add_parser("run", help="run the chunks not yet in --out, then merge the results")
    run.add_argument("spec", help="study spec (YAML), e.g. config/studies/paper.yaml")
    run.add_argument("overrides", nargs="*", metavar="key=a,b",
                     help="add or override a grid axis (dotted config key); runs=N, seed=S")
    run.add_argument("--out", required=True, help="results folder (reused: finished chunks are skipped)")
    run.add_argument("--engine", choices=("local", "dask"), default="local",
                     help="local: a process pool on this machine (default); dask: an existing Dask cluster")
    run.add_argument("--address", default=None, help="--engine dask: the scheduler, e.g. tcp://10.0.0.5:8786")
    run.add_argument("--jobs", type=argtypes.int_at_least(1, "--jobs"), default=os.cpu_count() or 1,
                     help="--engine local: worker processes (default: the cores)")
    run.add_argument("--force", action="store_true", help="discard the chunks of another spec in --out")
    run.add_argument("--dry-run", action="store_true", help="print the cells, episodes and a CPU-time estimate")
    run.add_argument("--no-figures", action="store_true")
    run.add_argument("--no-progress", action="store_true")
    status = verbs.add_parser("status", help="cells and episodes done and left in a study folder")
    status.add_argument("dir")
    report = verbs.add_parser("report", help="tables, figures and report.html of a finished study folder")
    report.add_argument("dir")
    report.add_argument("--no-figures", action="store_true")


def _study_of(folder: Path):
    from mhmr_lab.study import read_manifest
    from mhmr_lab.study_spec import load_study
    if read_manifest(folder) is None or not (folder / "study.yaml").is_file():
        raise ConfigError(f"study: {folder} holds no study (want the --out folder of `mhmr study run`)")
    study = load_study(folder / "study.yaml")
    if study.episode_hash() != read_manifest(folder)["episode_hash"]:
        raise ConfigError(f"study: {folder}/study.yaml no longer gives the episodes of its chunks "
                          "(config/ changed since the study ran); rerun it with --force")
    return study


def cmd_study(args) -> int:
    from mhmr_lab.study import run_study, status
    from mhmr_lab.study_spec import load_study
    if args.study_command == "run":
        if args.engine == "dask" and not args.address:
            raise ConfigError("mhmr study run: --engine dask needs --address tcp://HOST:PORT")
        if args.engine == "local" and args.address:
            raise ConfigError("mhmr study run: --address needs --engine dask")
        study = load_study(args.spec, args.overrides)
        if args.dry_run:
            from mhmr_lab.study import dry_run
            print(dry_run(study))
            return 0
        out = Path(args.out)
        run_study(study, out, engine=args.engine, jobs=args.jobs, address=args.address, force=args.force,
                  progress=not args.no_progress, figures=not args.no_figures)
        print(f"wrote {out / 'per_run.csv'}, {out / 'summary.csv'}, {out / 'summary.md'}"
              + (f", {out / 'claims.csv'}" if (out / "claims.csv").is_file() else ""))
        return 0
    folder = Path(args.dir)
    if args.study_command == "status":
        state = status(folder)
        print(f"cells {state['cells_done']}/{state['cells']} done, {state['cells'] - state['cells_done']} left; "
              f"episodes {state['episodes_done']}/{state['episodes']} done, "
              f"{state['episodes'] - state['episodes_done']} left; chunks {state['chunks_done']}/{state['chunks']}; "
              f"engine {state['engine']}; {'merged' if state['merged'] else 'not merged yet'}")
        return 0
    from mhmr_lab.study_report import build_report
    path = build_report(_study_of(folder), folder, figures=not args.no_figures)
    print(f"wrote {path}")
    return 0


COMMANDS = {"study": cmd_study}
