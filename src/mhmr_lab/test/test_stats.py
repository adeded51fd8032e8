"""Sweep statistics against hand-computed values (SPEC section 5)."""
from __future__ import annotations

import math
import warnings

import pytest

from mhmr_lab.stats import (ID_COLUMNS, METRIC_NAMES, compare, describe, read_per_run_csv, summarize,
                                write_per_run_csv, write_summary_csv, write_summary_markdown)


def rows_for(team, model, values, metric="success_rate", terrain="flat"):
    return [{"model": model, "team": team, "terrain": terrain, "run": i, "seed": 0, metric: v}
            for i, v in enumerate(values)]


def test_metric_names_in_the_agreed_order():
    assert METRIC_NAMES == (
        "success_rate", "mean_completion_time_s", "std_completion_time_s", "success_rate_simple",
        "success_rate_medium", "success_rate_complex", "error_rate", "agent_utilization",
        "allocation_efficiency", "throughput", "total_distance_m", "distance_per_task_m", "collisions",
        "collisions_per_step", "steps", "trust_overrides", "tasks_completed", "attempts", "failed_attempts",
        "trust_calibration_error", "trust_skill_rank_corr", "trust_rise_fraction", "trust_change", "trust_updates")
    assert ID_COLUMNS == ("model", "team", "terrain", "run", "seed")


def test_describe_hand_computed():
    # [1, 2, 3]: mean 2, sd 1, half = t_{0.975, 2} / sqrt(3) = 4.302652729749464 / 1.7320508 = 2.4841377
    d = describe([1, 2, 3])
    assert d["n"] == 3 and d["mean"] == 2.0 and d["std"] == 1.0
    assert d["ci_half"] == pytest.approx(2.4841377117195456, rel=1e-12)
    assert d["ci_low"] == pytest.approx(2.0 - 2.4841377117195456)
    assert d["ci_high"] == pytest.approx(2.0 + 2.4841377117195456)
    # 90%: t_{0.95, 2} = 2.919985580
    assert describe([1, 2, 3], confidence=0.9)["ci_half"] == pytest.approx(2.919985580355516 / math.sqrt(3))


def test_describe_ignores_nan_and_reports_n_used():
    d = describe([1.0, float("nan"), 2.0, None, 3.0])
    assert d["n"] == 3 and d["mean"] == 2.0 and d["std"] == 1.0
    single = describe([float("nan"), 5.0])
    assert single["n"] == 1 and single["mean"] == 5.0 and math.isnan(single["std"]) and math.isnan(single["ci_half"])
    empty = describe([float("nan")])
    assert empty["n"] == 0 and math.isnan(empty["mean"])


def test_comparison_against_hand_and_scipy_values():
    a, b = [1, 2, 3, 4, 5], [2, 4, 6, 8, 10]
    c = compare(a, b)
    # Welch: t = -3 / sqrt(2.5/5 + 10/5) = -1.8973666, df = 2.5^2 / (0.5^2/4 + 2^2/4) = 5.882353
    assert c["p_welch"] == pytest.approx(0.10753119493062718, rel=1e-10)
    assert c["p_mannwhitney"] == pytest.approx(0.14123816388881966, rel=1e-10)
    # pooled sd = sqrt((4*2.5 + 4*10) / 8) = 2.5; d = (3 - 6) / 2.5
    assert c["cohens_d"] == pytest.approx(-1.2)
    # pairs a > b: 4, a < b: 19, ties 2 -> (4 - 19) / 25
    assert c["cliffs_delta"] == pytest.approx(-0.6)


def test_constant_samples_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        same = compare([0.5] * 4, [0.5] * 4)
        assert same == {"p_welch": 1.0, "p_mannwhitney": 1.0, "cohens_d": 0.0, "cliffs_delta": 0.0}
        apart = compare([1.0] * 4, [0.0] * 4)
        assert apart["p_welch"] == 0.0 and apart["cohens_d"] == math.inf and apart["cliffs_delta"] == 1.0
        one_constant = compare([1.0, 1.0, 1.0], [0.0, 1.0, 2.0])
        assert 0.0 < one_constant["p_welch"] <= 1.0 and one_constant["cohens_d"] == 0.0
        d = describe([0.7, 0.7, 0.7])
        assert d["std"] == 0.0 and d["ci_half"] == 0.0
        tiny = compare([1.0], [2.0])
        assert math.isnan(tiny["p_welch"]) and math.isnan(tiny["cohens_d"]) and tiny["cliffs_delta"] == -1.0


def test_summarize_groups_and_baseline():
    rows = (rows_for("2h2r", "notrust", [2, 4, 6, 8, 10]) + rows_for("2h2r", "ect", [1, 2, 3, 4, 5])
            + rows_for("5h5r", "ect", [1, 1, 1], terrain="rough"))
    summary = summarize(rows, metrics=("success_rate",))
    assert [(s["team"], s["model"]) for s in summary] == [("2h2r", "notrust"), ("2h2r", "ect"), ("5h5r", "ect")]
    base, ect, lonely = summary
    assert base["success_rate_mean"] == 6.0 and base["n_runs"] == 5 and base["success_rate_n"] == 5
    assert math.isnan(base["success_rate_p_welch"])  # the baseline is not compared with itself
    assert ect["success_rate_p_welch"] == pytest.approx(0.10753119493062718, rel=1e-10)
    assert ect["success_rate_cohens_d"] == pytest.approx(-1.2)
    assert lonely["terrain"] == "rough" and math.isnan(lonely["success_rate_p_welch"])  # no baseline in 5h5r


def test_summarize_nan_metric_reports_n_used():
    rows = rows_for("2h2r", "notrust", [1.0, float("nan"), 3.0], metric="distance_per_task_m")
    s = summarize(rows, metrics=("distance_per_task_m",))[0]
    assert s["n_runs"] == 3 and s["distance_per_task_m_n"] == 2 and s["distance_per_task_m_mean"] == 2.0


def full_rows():
    rows = []
    for model in ("notrust", "ect"):
        for run in range(3):
            row = {"model": model, "team": "2h2r", "terrain": "flat", "run": run, "seed": 42}
            for k, metric in enumerate(METRIC_NAMES):
                row[metric] = (run + 1) * 0.1 + k / 3.0 + (0.05 if model == "ect" else 0.0)
            row["collisions"] = run
            row["steps"] = 500 - run
            row["distance_per_task_m"] = float("nan") if run == 1 else 12.3456789012345
            rows.append(row)
    return rows


def test_per_run_csv_round_trip_is_byte_identical(tmp_path):
    first = write_per_run_csv(full_rows(), tmp_path / "a.csv")
    header = first.read_text().splitlines()[0].split(",")
    assert header == list(ID_COLUMNS) + list(METRIC_NAMES)
    rows = read_per_run_csv(first)
    assert rows[0]["model"] == "notrust" and rows[0]["run"] == 0 and rows[2]["collisions"] == 2
    assert rows[0]["success_rate"] == full_rows()[0]["success_rate"]
    assert math.isnan(rows[1]["distance_per_task_m"])
    second = write_per_run_csv(rows, tmp_path / "b.csv")
    assert first.read_bytes() == second.read_bytes()


def test_summary_files(tmp_path):
    summary = summarize(full_rows())
    csv_path = write_summary_csv(summary, tmp_path / "summary.csv")
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("team,model,terrain,n_runs,baseline,confidence,success_rate_n,success_rate_mean")
    assert len(lines) == 3
    md = write_summary_markdown(summary, tmp_path / "summary.md").read_text()
    assert "## Team 2h2r (flat)" in md
    assert "| `ect` |" in md and "Cliff's δ" in md and "±" in md
    assert "95% CI" in md and "vs `notrust`" in md
    other = write_summary_markdown(summarize(full_rows(), confidence=0.9, baseline="ect"), tmp_path / "o.md").read_text()
    assert "90% CI" in other and "vs `ect`" in other and "Comparisons with `ect`" in other


def test_markdown_significance_markers(tmp_path):
    rows = (rows_for("2h2r", "notrust", [0.1, 0.2, 0.15, 0.12, 0.18])
            + rows_for("2h2r", "ect", [0.9, 0.8, 0.85, 0.88, 0.82]) + rows_for("2h2r", "monir", [0.1, 0.2, 0.15, 0.13, 0.17]))
    md = write_summary_markdown(summarize(rows, metrics=("success_rate",)), tmp_path / "s.md",
                                metrics=("success_rate",)).read_text()
    ect_line = next(line for line in md.splitlines() if line.startswith("| `ect` | 5 |"))
    monir_line = next(line for line in md.splitlines() if line.startswith("| `monir` | 5 |"))
    assert ect_line.rstrip(" |").endswith("**")
    assert "*" not in monir_line
