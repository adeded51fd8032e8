"""A catalogue of broken plugins, installed next to mhmr, run through the real CLI.

Every case must behave like bad input (SPEC section 9): exit code 2, exactly
one line on stderr naming the plugin and what is wrong, no traceback, and an
earlier results folder left as it was. And a broken plugin installed
alongside must not stop a run of a built-in: only the part a config names is
imported.

Each broken plugin is a minimal installed distribution (``plugin_dists``) in a
temporary folder that reaches the CLI through PYTHONPATH.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import pytest

from plugin_dists import install_template, make_distribution, mhmr, with_paths

SENTINEL = "sentinel: results of an earlier sweep\n"
MODELS, POLICIES = "mhmr.trust_models", "mhmr.allocation_policies"

# Guo & Yang's Beta model with defaults, the base of the models that go wrong at run time.
BETA = """
    import numpy as np
    from trust_server.models.guo_yang import GuoYang
    from trust_server.models.params import Number

    class Beta(GuoYang):
        PARAMS = {k: Number(0.0, lo_open=k.endswith("0"), default=1.0) for k in ("alpha0", "beta0", "w_s", "w_f")}
"""

#: distribution name -> (modules, entry points)
PLUGINS = {
    "needs-missing-lib": ({"needs_missing_lib": "import mhmr_no_such_dependency\n"},
                          {MODELS: {"needs_lib": "needs_missing_lib:Model"}}),
    "not-a-model": ({"not_a_model": "def build(params, team):\n    return None\n"},
                    {MODELS: {"not_a_model": "not_a_model:build"}}),
    "shadows-ect": ({"shadows_ect": "from trust_server.models.ect import ECT as Model\n"},
                    {MODELS: {"ect": "shadows_ect:Model"}}),
    "twin-a": ({"twin_a": "from trust_server.models.notrust import NoTrust as Model\n"},
               {MODELS: {"twin": "twin_a:Model"}}),
    "twin-b": ({"twin_b": "from trust_server.models.notrust import NoTrust as Model\n"},
               {MODELS: {"twin": "twin_b:Model"}}),
    "no-default": ({"no_default": BETA + """
    class NoDefault(Beta):
        name = "no_default"
        PARAMS = {**Beta.PARAMS, "w_f": Number(0.0)}
    """}, {MODELS: {"no_default": "no_default:NoDefault"}}),
    "nan-trust": ({"nan_trust": BETA + """
    class NanAfterFailures(Beta):
        '''NaN once an agent has failed twice in a human's eyes.'''
        name = "nan_trust"

        def overall_grid(self):
            return np.where(self.beta >= 3, np.nan, super().overall_grid())
    """}, {MODELS: {"nan_trust": "nan_trust:NanAfterFailures"}}),
    "above-one": ({"above_one": BETA + """
    class AboveOne(Beta):
        '''1.5 x Beta trust: above 1 once trust passes 2/3.'''
        name = "above_one"

        def overall_grid(self):
            return 1.5 * super().overall_grid()
    """}, {MODELS: {"above_one": "above_one:AboveOne"}}),
    "crashes-in-observe": ({"crashes_in_observe": BETA + """
    class CrashesInObserve(Beta):
        '''A bug: a success divides by zero.'''
        name = "crashes_in_observe"

        def observe(self, outcome, observers):
            super().observe(outcome, observers)
            self.ratio = 1 // int(not outcome.success)
    """}, {MODELS: {"crashes_in_observe": "crashes_in_observe:CrashesInObserve"}}),
    "greedy-policy": ({"greedy_policy": """
        def everyone_first(*, free, candidates, **_):
            return {agent: candidates[0].id for agent in free}
    """}, {POLICIES: {"everyone_first": "greedy_policy:everyone_first"}}),
    "policy-crashes-on-import": ({"policy_import": "raise RuntimeError('no GPU found')\n"},
                                 {POLICIES: {"gpu_policy": "policy_import:policy"}}),
}


@dataclass(frozen=True)
class Case:
    """``args`` may use {out} (a results folder holding a sentinel per_run.csv)
    and {cfg} (a file holding ``config``); ``plugins`` are installed for it."""

    name: str
    plugins: tuple[str, ...]
    args: str
    config: str | None
    expect: tuple[str, ...]


RUN = "run --mode batch --team 2h2r"
CASES = [
    Case("fails to import", ("needs-missing-lib",), f"{RUN} --model needs_lib", None,
         ("trust model 'needs_lib' (needs-missing-lib 0.1, needs_missing_lib:Model) failed to import",
          "ModuleNotFoundError", "mhmr_no_such_dependency")),
    Case("fails to import in a sweep", ("needs-missing-lib",), "sweep --models notrust,needs_lib --out {out}", None,
         ("trust model 'needs_lib'", "failed to import")),
    Case("not a TrustModel", ("not-a-model",), f"{RUN} --model not_a_model", None,
         ("trust model 'not_a_model' (not-a-model 0.1, not_a_model:build) is not a TrustModel subclass",
          "function")),
    Case("clashes with a built-in", ("shadows-ect",), f"{RUN} --model ect", None,
         ("trust.model", "trust model 'ect' of shadows-ect 0.1 clashes with the built-in 'ect'", "rename it")),
    Case("clashes with a built-in in a sweep", ("shadows-ect",), "sweep --models notrust,ect --out {out}", None,
         ("clashes with the built-in 'ect'",)),
    Case("two plugins, one name", ("twin-a", "twin-b"), f"{RUN} --model twin", None,
         ("--model", "trust model 'twin' is registered by more than one distribution (twin-a 0.1, twin-b 0.1)")),
    Case("parameter without a default", ("no-default",), f"{RUN} --model no_default", None,
         ("trust model 'no_default' (no-default 0.1, no_default:NoDefault)", "parameter 'w_f' has no default")),
    Case("NaN trust at run time", ("nan-trust",), f"{RUN} --model nan_trust", None,
         ("trust model 'nan_trust' returned nan as human_", "trust in agent ", " task of complexity ",
          "must be a finite number in [0, 1]")),
    Case("NaN trust in a sweep", ("nan-trust",), "sweep --models notrust,nan_trust --teams 2h2r --runs 2 "
         "--no-progress --out {out}", None, ("trust model 'nan_trust' returned nan",)),
    Case("trust above one at run time", ("above-one",), f"{RUN} --model above_one", None,
         ("trust model 'above_one' returned 1.", "trust in agent ", "must be a finite number in [0, 1]")),
    Case("a plugin raises at run time", ("crashes-in-observe",), f"{RUN} --model crashes_in_observe", None,
         ("trust model 'crashes_in_observe': observe() raised ZeroDivisionError: integer division or modulo by zero",)),
    Case("policy assigns a POI twice", ("greedy-policy",), f"{RUN} --model notrust --config {{cfg}}",
         "allocator: {policy: everyone_first}\n",
         ("allocation policy 'everyone_first' at step 0: assigned POI ", " to agents 0 and 1 (one agent per POI)")),
    Case("policy fails to import", ("policy-crashes-on-import",), "sweep --models notrust --config {cfg} --out {out}",
         "allocator: {policy: gpu_policy}\n",
         ("allocation policy 'gpu_policy' (policy-crashes-on-import 0.1, policy_import:policy) failed to import",
          "RuntimeError: no GPU found")),
    Case("plugin parameter out of range", ("template",), f"{RUN} --model ewma --config {{cfg}}",
         "models: {ewma: {rate: 2}}\n", ("models.ewma.rate must be a number in (0, 1] (got 2)",)),
    Case("unknown plugin parameter", ("template",), "sweep --models ewma --config {cfg} --out {out}",
         "models: {ewma: {half_life: 3}}\n", ("unknown key models.ewma.half_life (allowed: initial, rate)",)),
    Case("unknown model lists the plugins", ("template",), f"{RUN} --model ewmaa", None,
         ("--model", "'ewmaa'", "allowed: ali_et_al, ect, guo_et_al, guo_yang, monir, notrust, xu_dudek, ewma")),
]


@pytest.fixture(scope="module")
def sites(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_plugins")
    found = {name: make_distribution(root, name, modules, eps) for name, (modules, eps) in PLUGINS.items()}
    found["template"] = install_template(root)
    return found


def _run_case(case: Case, sites: dict, where) -> tuple:
    where.mkdir(parents=True)
    out = where / "results"
    out.mkdir()
    (out / "per_run.csv").write_text(SENTINEL)
    cfg = where / "plugin.yaml"
    if case.config is not None:
        cfg.write_text(case.config)
    proc = mhmr(case.args.format(out=out, cfg=cfg).split(), with_paths(None, *(sites[p] for p in case.plugins)))
    return proc, out


@pytest.fixture(scope="module")
def results(sites, tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_plugin_runs")
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {case.name: pool.submit(_run_case, case, sites, root / f"case{i}") for i, case in enumerate(CASES)}
        return {name: future.result() for name, future in futures.items()}


def assert_one_line(stderr: str, expect: tuple[str, ...]) -> None:
    assert "Traceback" not in stderr
    lines = stderr.strip("\n").splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}: {stderr!r}"
    assert lines[0].startswith("mhmr: error: ")
    for part in expect:
        assert part in lines[0], f"{part!r} missing from: {lines[0]}"


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_a_bad_plugin_is_one_clear_line(case, results):
    proc, out = results[case.name]
    assert proc.returncode == 2, f"exit {proc.returncode}, stderr: {proc.stderr}"
    assert_one_line(proc.stderr, case.expect)
    # the earlier results are untouched and no result was written (a sweep
    # that fails at run time has already checked it may write figures/)
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == ["per_run.csv"]
    assert (out / "per_run.csv").read_text() == SENTINEL


def test_broken_plugins_alongside_do_not_stop_a_builtin_run(sites):
    env = with_paths(None, *sites.values())      # every broken plugin at once
    proc = mhmr(["run", "--mode", "batch", "--team", "2h2r", "--model", "guo_yang", "--json"], env)
    assert proc.returncode == 0, proc.stderr
    assert '"model": "guo_yang"' in proc.stdout


def test_mhmr_models_lists_the_good_and_names_each_broken_plugin(sites):
    env = with_paths(None, *sites.values())
    proc = mhmr(["models"], env)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    for name in ("notrust", "ect", "ewma", "nan_trust"):
        assert f"  {name} " in proc.stdout
    errors = proc.stderr.strip().splitlines()
    assert len(errors) == 5, errors      # the five that cannot load; the others only fail at run time
    for part in ("'needs_lib'", "'not_a_model'", "'no_default'", "clashes with the built-in 'ect'",
                 "'twin' is registered by more than one distribution"):
        assert sum(part in line for line in errors) == 1, (part, errors)
    assert all(line.startswith("mhmr: error: ") for line in errors)


def test_a_runtime_error_in_a_ros_trust_server_ends_the_run_with_its_line(sites, ros_env, tmp_path):
    """The trust server node refuses the NaN, exits 2, is not restarted (it
    would refuse again), and ``mhmr run`` exits 2 with the node's reason."""
    env = with_paths(ros_env, sites["nan-trust"])
    proc = mhmr(["run", "--team", "2h2r", "--model", "nan_trust", "--layout", "single",
                 "--domain", env["ROS_DOMAIN_ID"], "--run-dir", str(tmp_path / "run")], env, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "restarted" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("mhmr: error: trust_server: trust model 'nan_trust' returned nan as human_"), last
