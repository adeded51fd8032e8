"""Sweep statistics: per-run CSV, summaries with confidence intervals, and
significance tests against the baseline model (SPEC section 5).

Metric definitions: ``docs/metrics.md``. A sweep produces one per-run row per
(model, team, run); ``summarize`` turns them into one row per (team, model)::

    team, model, terrain, n_runs, baseline, confidence, and for every metric m:
    m_n, m_mean, m_std, m_ci_half, m_ci_low, m_ci_high,
    m_p_welch, m_p_mannwhitney, m_cohens_d, m_cliffs_delta

``m_n`` counts the runs with a finite value (NaNs are ignored). The four
comparison columns compare the model with the baseline model of the same team
and are NaN on the baseline's own row (or when there is no baseline).
"""
from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy import stats as sps

from mhmr_world.core.calibration import CALIBRATION_METRIC_NAMES
from mhmr_world.core.metrics import METRIC_NAMES as WORLD_METRIC_NAMES

#: Columns of per_run.csv after ID_COLUMNS, in order (docs/metrics.md): the
#: world computes them, so its list is the one list.
METRIC_NAMES: tuple[str, ...] = WORLD_METRIC_NAMES
ID_COLUMNS: tuple[str, ...] = ("model", "team", "terrain", "run", "seed")

#: Unit of each metric, for table headers and plot axes.
METRIC_UNITS: dict[str, str] = {
    "success_rate": "fraction", "mean_completion_time_s": "s", "std_completion_time_s": "s",
    "success_rate_simple": "fraction", "success_rate_medium": "fraction", "success_rate_complex": "fraction",
    "error_rate": "fraction", "agent_utilization": "fraction", "allocation_efficiency": "tasks/m",
    "throughput": "tasks/step", "total_distance_m": "m", "distance_per_task_m": "m/task",
    "collisions": "count", "collisions_per_step": "1/step", "steps": "steps", "trust_overrides": "count",
    "tasks_completed": "count", "attempts": "count", "failed_attempts": "count",
    "trust_calibration_error": "abs. difference", "trust_skill_rank_corr": "Spearman rho",
    "trust_rise_fraction": "fraction", "trust_change": "trust", "trust_updates": "count",
}

#: Metrics shown in the Markdown summary (the paper's table plus a few).
KEY_METRICS: tuple[str, ...] = (
    "success_rate", "mean_completion_time_s", "error_rate", "agent_utilization",
    "allocation_efficiency", "throughput", "distance_per_task_m", "collisions", "trust_overrides",
)

#: Trust against the truth (docs/metrics.md), a table of their own in the summary.
CALIBRATION_METRICS: tuple[str, ...] = CALIBRATION_METRIC_NAMES

STAT_NAMES: tuple[str, ...] = ("n", "mean", "std", "ci_half", "ci_low", "ci_high")
COMPARISON_NAMES: tuple[str, ...] = ("p_welch", "p_mannwhitney", "cohens_d", "cliffs_delta")

NAN = float("nan")


# --------------------------------------------------------------------------- descriptive statistics

def finite_values(values: Iterable[Any]) -> np.ndarray:
    """The values as floats, without None, NaN and non-numbers."""
    out = []
    for value in values:
        if value is None or isinstance(value, str) or isinstance(value, bool):
            continue
        value = float(value)
        if not math.isnan(value):
            out.append(value)
    return np.asarray(out, dtype=float)


def describe(values: Iterable[Any], confidence: float = 0.95) -> dict[str, float]:
    """n, mean, std (ddof=1) and the Student-t confidence interval of the mean.

    CI half-width = t_{(1+confidence)/2, n-1} * std / sqrt(n); NaN for n < 2
    (std and CI), NaN mean for n = 0.
    """
    x = finite_values(values)
    n = int(x.size)
    constant = n >= 1 and np.ptp(x) == 0.0
    mean = float(x[0]) if constant else float(x.mean()) if n else NAN
    if n >= 2:
        std = 0.0 if constant else float(x.std(ddof=1))
        half = 0.0 if std == 0.0 else float(sps.t.ppf(0.5 + confidence / 2.0, n - 1) * std / math.sqrt(n))
    else:
        std = half = NAN
    return {"n": n, "mean": mean, "std": std, "ci_half": half, "ci_low": mean - half, "ci_high": mean + half}


# --------------------------------------------------------------------------- comparisons

def welch_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Welch's t-test p-value; 1.0 for two identical constant samples,
    0.0 for two different constant samples, NaN when a sample has < 2 values."""
    if a.size < 2 or b.size < 2:
        return NAN
    if np.ptp(a) == 0.0 and np.ptp(b) == 0.0:
        return 1.0 if a[0] == b[0] else 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(sps.ttest_ind(a, b, equal_var=False).pvalue)
    return p


def mann_whitney_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Mann-Whitney U p-value; 1.0 when every value is the same."""
    if a.size < 1 or b.size < 1:
        return NAN
    both = np.concatenate([a, b])
    if np.ptp(both) == 0.0:
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(sps.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return p


def _exact_mean(x: np.ndarray) -> float:
    """The mean, exactly the value itself for a constant sample (no rounding drift)."""
    return float(x[0]) if np.ptp(x) == 0.0 else float(x.mean())


def cohens_d(a: np.ndarray, b: np.ndarray) -> float:
    """(mean a - mean b) / pooled sd; 0 when both means are equal and the
    pooled sd is 0, +-inf when only the sd is 0, NaN with < 3 values in all."""
    if a.size < 1 or b.size < 1 or a.size + b.size < 3:
        return NAN
    mean_a, mean_b = _exact_mean(a), _exact_mean(b)
    diff = mean_a - mean_b
    ss = float(((a - mean_a) ** 2).sum() + ((b - mean_b) ** 2).sum())
    pooled = math.sqrt(ss / (a.size + b.size - 2))
    if pooled == 0.0:
        return 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
    return diff / pooled


def cliffs_delta(a: np.ndarray, b: np.ndarray) -> float:
    """P(a > b) - P(a < b) over all pairs, in [-1, 1]."""
    if a.size < 1 or b.size < 1:
        return NAN
    greater = int((a[:, None] > b[None, :]).sum())
    less = int((a[:, None] < b[None, :]).sum())
    return (greater - less) / float(a.size * b.size)


def compare(values: Iterable[Any], baseline_values: Iterable[Any]) -> dict[str, float]:
    """Welch and Mann-Whitney p-values and both effect sizes, model vs baseline."""
    a, b = finite_values(values), finite_values(baseline_values)
    return {"p_welch": welch_p(a, b), "p_mannwhitney": mann_whitney_p(a, b),
            "cohens_d": cohens_d(a, b), "cliffs_delta": cliffs_delta(a, b)}


# --------------------------------------------------------------------------- summary

def _ordered_unique(values: Iterable[Any]) -> list[Any]:
    seen: dict[Any, None] = {}
    for value in values:
        seen.setdefault(value, None)
    return list(seen)


def summarize(rows: list[dict], metrics: Sequence[str] = METRIC_NAMES, confidence: float = 0.95,
              baseline: str = "notrust") -> list[dict]:
    """One row per (team, model), teams and models in first-seen order; see the
    module docstring for the columns."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"summarize: confidence must be in (0, 1) (got {confidence})")
    groups: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["team"], row["model"]), []).append(row)
    summary = []
    for team in _ordered_unique(row["team"] for row in rows):
        base_rows = groups.get((team, baseline))
        for model in _ordered_unique(row["model"] for row in rows if row["team"] == team):
            group = groups[(team, model)]
            terrains = _ordered_unique(str(row.get("terrain", "")) for row in group)
            out: dict[str, Any] = {"team": team, "model": model, "terrain": "/".join(terrains), "n_runs": len(group),
                                   "baseline": baseline, "confidence": float(confidence)}
            for metric in metrics:
                values = [row.get(metric) for row in group]
                for key, value in describe(values, confidence).items():
                    out[f"{metric}_{key}"] = value
                if base_rows is not None and model != baseline:
                    comparison = compare(values, [row.get(metric) for row in base_rows])
                else:
                    comparison = dict.fromkeys(COMPARISON_NAMES, NAN)
                for key, value in comparison.items():
                    out[f"{metric}_{key}"] = value
            summary.append(out)
    return summary


def summary_columns(metrics: Sequence[str] = METRIC_NAMES) -> list[str]:
    per_metric = [f"{m}_{s}" for m in metrics for s in STAT_NAMES + COMPARISON_NAMES]
    return ["team", "model", "terrain", "n_runs", "baseline", "confidence"] + per_metric


def _metrics_in(summary: list[dict]) -> list[str]:
    if not summary:
        return list(METRIC_NAMES)
    keys = set(summary[0])
    known = [m for m in METRIC_NAMES if f"{m}_mean" in keys]
    suffix = "_mean"
    extra = [k[: -len(suffix)] for k in summary[0] if k.endswith(suffix) and k[: -len(suffix)] not in known]
    return known + extra


# --------------------------------------------------------------------------- CSV

def _cell(value: Any) -> str:
    """A CSV cell: floats as repr (shortest exact round trip), None as empty."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _parse(text: str) -> Any:
    """Inverse of ``_cell`` for numbers: '3' -> 3, '3.0' -> 3.0, 'nan' -> nan, '' -> None."""
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def write_per_run_csv(rows: list[dict], path: str | Path) -> Path:
    """model, team, terrain, run, seed, then METRIC_NAMES, then any extra keys
    (first-seen order); floats written exactly, so a re-read rewrites identically."""
    path = Path(path)
    columns = list(ID_COLUMNS) + list(METRIC_NAMES)
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return _write_csv(path, columns, rows)


def _write_csv(path: Path, columns: list[str], rows: list[dict]) -> Path:
    """Rows under a header of ``columns``; floats written exactly (see _cell)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(column)) for column in columns])
    return path


def read_per_run_csv(path: str | Path) -> list[dict]:
    """Rows as dicts; model/team/terrain stay strings, numbers are parsed."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            raise ValueError(f"{path}: empty file, expected a header with {', '.join(ID_COLUMNS)}")
        missing = [c for c in ("model", "team") if c not in reader.fieldnames]
        if missing:
            raise ValueError(f"{path}: missing column '{missing[0]}' "
                             f"(header must start with {', '.join(ID_COLUMNS)})")
        rows = []
        for row in reader:
            rows.append({key: (value if key in ("model", "team", "terrain") else _parse(value))
                         for key, value in row.items()})
    return rows


def write_summary_csv(summary: list[dict], path: str | Path) -> Path:
    path = Path(path)
    columns = summary_columns(_metrics_in(summary))
    for row in summary:
        for key in row:
            if key not in columns:
                columns.append(key)
    return _write_csv(path, columns, summary)


# --------------------------------------------------------------------------- Markdown

def format_number(x: float) -> str:
    """Compact, exponent-free where reasonable: 1234 -> '1234', 0.8123 -> '0.812'."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    x = float(x)
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    size = abs(x)
    if size == 0.0:
        return "0"
    if size >= 1000:
        return f"{x:.0f}"
    if size >= 100:
        return f"{x:.1f}"
    if size >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def format_p(p: float) -> str:
    if p is None or math.isnan(p):
        return "–"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def significance_marker(p: float) -> str:
    """'**' for p < 0.01, '*' for p < 0.05, '' otherwise (Welch's test)."""
    if p is None or math.isnan(p):
        return ""
    return "**" if p < 0.01 else "*" if p < 0.05 else ""


def _mean_table(rows: list[dict], metrics: Sequence[str]) -> list[str]:
    """Markdown rows: per model, mean ± CI half-width of each metric, with significance markers."""
    header = ["model", "runs"] + [f"{m} ({METRIC_UNITS.get(m, '')})" if METRIC_UNITS.get(m) else m for m in metrics]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * 2 + ["---:"] * len(metrics)) + "|"]
    for row in rows:
        cells = [f"`{row['model']}`", str(row.get("n_runs", ""))]
        for m in metrics:
            mean, half = row.get(f"{m}_mean", NAN), row.get(f"{m}_ci_half", NAN)
            cell = format_number(mean)
            if not math.isnan(half):
                cell += f" ± {format_number(half)}"
            cell += significance_marker(row.get(f"{m}_p_welch", NAN))
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def write_summary_markdown(summary: list[dict], path: str | Path, metrics: Sequence[str] = KEY_METRICS,
                           baseline: str | None = None, confidence: float | None = None,
                           calibration: Sequence[str] = CALIBRATION_METRICS) -> Path:
    """Per team: a table of mean ± CI half-width (marked * p<0.05, ** p<0.01 vs
    the baseline, Welch), then a table of p-values and effect sizes, then the
    trust calibration metrics (``calibration``; those the summary has).

    ``baseline`` and ``confidence`` default to what ``summarize`` recorded."""
    path = Path(path)
    first = summary[0] if summary else {}
    baseline = baseline if baseline is not None else first.get("baseline", "notrust")
    confidence = confidence if confidence is not None else first.get("confidence", 0.95)
    calibration = [m for m in calibration if f"{m}_mean" in first]
    level = f"{confidence * 100:g}%"
    lines = ["# Sweep summary", "",
             f"Values are mean ± {level} CI half-width (Student t) over runs. "
             f"Markers: * p < 0.05, ** p < 0.01 vs `{baseline}` (Welch's t-test). "
             "Metric definitions: docs/metrics.md.", ""]
    for team in _ordered_unique(row["team"] for row in summary):
        rows = [row for row in summary if row["team"] == team]
        terrain = rows[0].get("terrain", "")
        lines += [f"## Team {team}" + (f" ({terrain})" if terrain else ""), ""]
        lines += _mean_table(rows, metrics)
        compared = [row for row in rows if row["model"] != baseline]
        if compared and any(not math.isnan(row.get(f"{m}_p_welch", NAN))
                            or not math.isnan(row.get(f"{m}_cliffs_delta", NAN))
                            for row in compared for m in metrics):
            lines += [f"Comparisons with `{baseline}` ({team}):", "",
                      "| model | metric | Welch p | Mann-Whitney p | Cohen's d | Cliff's δ |",
                      "|---|---|---:|---:|---:|---:|"]
            for row in compared:
                for m in metrics:
                    lines.append(f"| `{row['model']}` | {m} | {format_p(row.get(f'{m}_p_welch', NAN))} | "
                                 f"{format_p(row.get(f'{m}_p_mannwhitney', NAN))} | "
                                 f"{format_number(row.get(f'{m}_cohens_d', NAN))} | "
                                 f"{format_number(row.get(f'{m}_cliffs_delta', NAN))} |")
            lines.append("")
        if calibration:
            lines += [f"Trust against the truth ({team}); nan: undefined, e.g. a constant trust:", ""]
            lines += _mean_table(rows, calibration)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
