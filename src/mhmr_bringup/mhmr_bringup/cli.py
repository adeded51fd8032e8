"""``mhmr``: run teams, sweep the paper's experiment, inspect a running team,
list the trust models and allocation policies (built-in and plugins).

Every bad input ends in one line on stderr naming the option or field and what
is allowed, with exit code 2 and no traceback; nothing already written is
touched before the input has been validated.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from mhmr_common import plugins
from mhmr_common.config import TEAMS_DIR, ConfigError, available
from mhmr_common.ros_env import DISCOVERY_MODES

from . import argtypes, parts_cli, study_cli, viz_cli
from .orchestrator import TeamError, Terminated

EXIT_FAILURE = 1
EXIT_USAGE = 2


class UsageError(ConfigError):
    """Bad command-line input."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + line
        raise UsageError(f"{self.prog}: {message}")


# ---------------------------------------------------------------------------- argument types
_int_at_least, _int_in_range, _positive_float = argtypes.int_at_least, argtypes.int_in_range, argtypes.positive_float

#: seeds and run indices key the random streams (mhmr_common.rng): one 32-bit word each
_MAX_KEY = 2**32 - 1
_MAX_RUNS = 100000    # as experiment.runs in the config schema


def _model(text: str) -> str:
    allowed = plugins.names(plugins.TRUST_MODELS)    # built-ins and plugins, nothing imported
    if text not in allowed:
        # a name two plugins claim is not unknown: say so (a built-in's name is refused by the config)
        raise argparse.ArgumentTypeError(plugins.ambiguity(plugins.TRUST_MODELS, text)
                                         or f"unknown model {text!r} (allowed: {', '.join(allowed)})")
    return text


def _team(text: str) -> str:
    teams = available(TEAMS_DIR)
    if text not in teams:
        raise argparse.ArgumentTypeError(f"unknown team {text!r} (allowed: {', '.join(teams)})")
    return text


def _list_of(item, name: str):
    def parse(text: str) -> list[str]:
        values = [v.strip() for v in text.split(",") if v.strip()]
        if not values:
            raise argparse.ArgumentTypeError(f"{name} must be a comma-separated, non-empty list")
        return [item(v) for v in values]
    return parse


_domain = argtypes.domain


# ---------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mhmr", description="Trust-aware task allocation for multi-human multi-robot teams.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one team for one or more episodes")
    run.add_argument("--mode", choices=("ros", "batch"), default="ros",
                     help="ros: every node its own ROS 2 process (default); batch: in-process")
    run.add_argument("--team", type=_team, default="2h2r")
    run.add_argument("--model", type=_model, default="ect")
    run.add_argument("--seed", type=_int_in_range(0, _MAX_KEY, "--seed"), default=0)
    run.add_argument("--run", dest="first_run", type=_int_in_range(0, _MAX_KEY, "--run"), default=0,
                     help="index of the first run (episode); runs are numbered from here")
    run.add_argument("--runs", type=_int_in_range(1, _MAX_RUNS, "--runs"), default=1)
    run.add_argument("--layout", choices=("process", "single"), default="process",
                     help="ros mode: one process per agent (default) or all agents in one process")
    run.add_argument("--agents-per-process", type=_int_at_least(1, "--agents-per-process"), default=1, metavar="N",
                     help="ros mode, process layout: N agents share each agent process (default 1); for teams "
                          "past the 120 DDS participants that host-only discovery reaches")
    run.add_argument("--rate", type=_positive_float("--rate"), default=None,
                     help="ros mode: cap on steps per second (default: as fast as the barrier allows)")
    run.add_argument("--realtime", action="store_true",
                     help="ros mode: one step every world.step_duration_s of wall time, stamps on the wall clock "
                          "(for real robots; --rate is for faster-than-real-time runs)")
    run.add_argument("--domain", type=_domain, default=None, help="ros mode: ROS_DOMAIN_ID (default: a free one)")
    run.add_argument("--discovery", choices=DISCOVERY_MODES, default="host",
                     help="ros mode: host keeps all DDS traffic on this host (default); subnet lets the team "
                          "span hosts on one subnet (UDP only, multicast discovery: config/dds/fastdds_subnet.xml)")
    run.add_argument("--max-respawns", dest="max_respawns", type=_int_in_range(0, 1000, "--max-respawns"), default=5,
                     help="ros mode: restarts per process (world included) before a death ends the run (default 5)")
    run.add_argument("--config", default=None, help="YAML file overriding any default of config/")
    run.add_argument("--json", action="store_true", help="print metrics as JSON")
    run.add_argument("--run-dir", default=None, help="ros mode: where logs and state go (default: a temp dir)")
    run.add_argument("--external", type=_list_of(str, "--external"), default=None, metavar="AGENT[,AGENT...]",
                     help="ros mode: agents played by processes not started here, e.g. uav_1,human_2 "
                          "(replaces team.external; docs/agent_contract.md)")
    viz_cli.run_options(run)

    sweep = sub.add_parser("sweep", help="the paper's experiment: models x teams x runs")
    sweep.add_argument("--mode", choices=("batch", "ros"), default="batch")
    sweep.add_argument("--models", type=_list_of(_model, "--models"), default=None)
    sweep.add_argument("--teams", type=_list_of(_team, "--teams"), default=None)
    sweep.add_argument("--runs", type=_int_in_range(1, _MAX_RUNS, "--runs"), default=None)
    sweep.add_argument("--seed", type=_int_in_range(0, _MAX_KEY, "--seed"), default=None)
    sweep.add_argument("--jobs", type=_int_at_least(1, "--jobs"), default=os.cpu_count() or 1)
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--config", default=None, help="YAML file overriding any default of config/")
    sweep.add_argument("--no-figures", action="store_true")
    sweep.add_argument("--no-progress", action="store_true")
    sweep.add_argument("--layout", choices=("process", "single"), default="process",
                       help="ros mode: one process per agent (default) or all agents in one process")
    sweep.add_argument("--agents-per-process", type=_int_at_least(1, "--agents-per-process"), default=1,
                       metavar="N", help="ros mode, process layout: N agents share each agent process (default 1)")
    sweep.add_argument("--discovery", choices=DISCOVERY_MODES, default="host",
                       help="ros mode: host (default) or subnet, as for run")

    study_cli.add_parsers(sub)
    viz_cli.add_parsers(sub)
    parts_cli.add_parsers(sub)
    from . import ros_tools
    ros_tools.add_parsers(sub)
    return parser


# ---------------------------------------------------------------------------- commands
def _print_metrics(result_rows: list[dict], as_json: bool) -> None:
    if as_json:
        clean = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
                 for row in result_rows]
        print(json.dumps(clean[0] if len(clean) == 1 else clean, indent=2))
        return
    for row in result_rows:
        print(f"run {row['run']}  model {row['model']}  team {row['team']}  terrain {row['terrain']}")
        for key, value in row.items():
            if key not in ("run", "model", "team", "terrain", "seed"):
                print(f"  {key:24s} {value:.6g}" if isinstance(value, float) else f"  {key:24s} {value}")


def cmd_run(args) -> int:
    from mhmr_lab.batch import load_overrides
    overrides = load_overrides(args.config)
    from mhmr_common.config import load_config
    cfg = load_config(args.team, args.model, overrides)  # validate before starting anything
    viz_cli.check_run_options(args)
    if args.external is not None:
        _use_external(cfg, args)
    if args.realtime and args.mode != "ros":
        raise UsageError(f"mhmr run: --realtime needs --mode ros (got --mode {args.mode})")
    if args.realtime and args.rate is not None:
        raise UsageError(f"mhmr run: --realtime steps every world.step_duration_s = {cfg['world']['step_duration_s']:g} s "
                         f"of wall time; leave out --rate (got --rate {args.rate:g})")
    if args.mode == "batch" and args.discovery != "host":
        raise UsageError(f"mhmr run: --discovery {args.discovery} needs --mode ros (got --mode batch)")
    if args.first_run + args.runs - 1 > _MAX_KEY:
        raise UsageError(f"mhmr run: --run + --runs - 1 must be <= {_MAX_KEY} (got {args.first_run + args.runs - 1})")
    from mhmr_lab.batch import check_episode_setup
    check_episode_setup(cfg, args.seed, args.first_run)
    if args.mode == "batch":
        from mhmr_lab.episode import run_episode
        rows = []
        q_tables = None
        try:
            for run in range(args.first_run, args.first_run + args.runs):
                result = run_episode(cfg, args.seed, run, q_tables=q_tables)
                if cfg["agents"]["carry_q"]:
                    q_tables = result.q_tables
                rows.append(result.row())
        except ConfigError:   # e.g. a plugin's NaN trust in run k: runs before k are not lost
            if rows:
                _print_metrics(rows, args.json)
            raise
        _print_metrics(rows, args.json)
        return 0
    from .orchestrator import run_team
    try:
        rows = run_team(cfg, args)
    except TeamError as exc:
        if exc.rows:  # the runs that did finish are not lost (also in metrics_run<k>.json)
            _print_metrics(exc.rows, args.json)
        raise
    _print_metrics(rows, args.json)
    return 0


def _use_external(cfg: dict, args) -> None:
    """--external: check the names against the team, then put them in the config."""
    from mhmr_common.config import validate
    from mhmr_common.team import build_team
    if args.mode != "ros":
        raise UsageError(f"mhmr run: --external needs --mode ros (got --mode {args.mode})")
    allowed = [spec.name for spec in build_team(cfg)]
    for name in args.external:
        if name not in allowed:
            raise UsageError(f"mhmr run: --external: unknown agent {name!r} of team {cfg['team']['name']} "
                             f"(allowed: {', '.join(allowed)})")
    cfg["team"]["external"] = list(dict.fromkeys(args.external))
    validate(cfg)


def cmd_sweep(args) -> int:
    from mhmr_common.config import load_config
    from mhmr_lab.batch import load_overrides, run_sweep
    overrides = load_overrides(args.config)
    experiment = load_config(overrides=overrides)["experiment"]
    models = args.models or experiment["models"]
    teams = args.teams or experiment["teams"]
    runs = args.runs or experiment["runs"]
    seed = experiment["seed"] if args.seed is None else args.seed
    out = Path(args.out)
    if args.mode == "batch" and args.discovery != "host":
        raise UsageError(f"mhmr sweep: --discovery {args.discovery} needs --mode ros (got --mode batch)")
    if args.mode == "ros":
        from .orchestrator import run_sweep_ros
        run_sweep_ros(models, teams, runs, seed, out, args.jobs, overrides, progress=not args.no_progress,
                      figures=not args.no_figures, layout=args.layout, discovery=args.discovery,
                      agents_per_process=args.agents_per_process)
    else:
        run_sweep(models, teams, runs, seed, out, args.jobs, overrides, progress=not args.no_progress,
                  figures=not args.no_figures)
    print(f"wrote {out / 'per_run.csv'}, {out / 'summary.csv'}, {out / 'summary.md'}, {out / 'config.yaml'}"
          + ("" if args.no_figures else f" and {out / 'figures'}/"))
    return 0


def _inspect(args) -> int:
    from . import ros_tools
    return ros_tools.COMMANDS[args.command](args)


COMMANDS = {"run": cmd_run, "sweep": cmd_sweep, **{name: _inspect for name in ("topics", "nodes", "echo", "hz", "call")}, **viz_cli.COMMANDS, **parts_cli.COMMANDS,
            **study_cli.COMMANDS}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"mhmr: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except TeamError as exc:
        print(f"mhmr: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        print("mhmr: terminated" if terminated else "mhmr: interrupted", file=sys.stderr)
        return 143 if terminated else 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
