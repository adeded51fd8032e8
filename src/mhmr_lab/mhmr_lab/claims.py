"""Paired comparisons of a study's cells, its claims, and their corrections.

Run r of two cells that share team and terrain ran on the same world (common
random numbers), so cells are compared run by run: the paired t-test on the
per-run differences, the mean difference with its Student-t confidence
interval, and Cohen's d_z (mean difference / sd of the differences).

- A study's ``comparisons`` (every cell against its baseline counterpart, every
  metric) are exploratory: their p-values are Benjamini-Hochberg adjusted over
  the whole study.
- Its ``claims`` are the hypotheses stated in advance: one-sided tests in the
  claimed direction, Holm adjusted over all the claims' tests of the study; a
  claim holds where the adjusted p is below 1 - confidence and the difference
  has the claimed sign.
"""
from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
from scipy import stats as sps

from .stats import NAN, describe, format_number, format_p

if TYPE_CHECKING:
    from .study_spec import Cell, Study

PAIRED_NAMES = ("diff", "diff_ci_low", "diff_ci_high", "dz", "p_paired", "p_bh")


# ----------------------------------------------------------------------------- statistics

def paired(a: dict[int, Any], b: dict[int, Any], confidence: float = 0.95,
           alternative: str = "two-sided") -> dict[str, float]:
    """Paired comparison of two cells' values keyed by run (runs where both are finite)."""
    runs = sorted(r for r in set(a) & set(b) if _finite(a[r]) and _finite(b[r]))
    x = np.array([float(a[r]) for r in runs])
    y = np.array([float(b[r]) for r in runs])
    d = x - y
    n = int(d.size)
    # fsum: differences that cancel exactly give a mean of exactly 0, not 1e-18
    out = {"n_pairs": n, "diff": math.fsum(d) / n if n else NAN, "diff_ci_low": NAN, "diff_ci_high": NAN,
           "dz": NAN, "p_paired": NAN}
    if n < 2:
        return out
    mean = out["diff"]
    if np.ptp(d) == 0.0:                       # every pair differs by the same amount: no spread to test
        mean = float(d[0])
        out.update(diff=mean, diff_ci_low=mean, diff_ci_high=mean,
                   dz=0.0 if mean == 0.0 else math.copysign(math.inf, mean))
        out["p_paired"] = _constant_p(mean, alternative)
        return out
    sd = float(d.std(ddof=1))
    half = float(sps.t.ppf(0.5 + confidence / 2.0, n - 1) * sd / math.sqrt(n))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(sps.ttest_rel(x, y, alternative=alternative).pvalue)
    out.update(diff_ci_low=mean - half, diff_ci_high=mean + half, dz=mean / sd, p_paired=p)
    return out


def _constant_p(diff: float, alternative: str) -> float:
    if alternative == "greater":
        return 0.0 if diff > 0 else 1.0
    if alternative == "less":
        return 0.0 if diff < 0 else 1.0
    return 1.0 if diff == 0.0 else 0.0


def _finite(value: Any) -> bool:
    return value is not None and not isinstance(value, (str, bool)) and math.isfinite(float(value))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (NaNs stay NaN and are not counted)."""
    idx = [i for i, p in enumerate(pvalues) if not math.isnan(p)]
    order = sorted(idx, key=lambda i: pvalues[i])
    m = len(order)
    out = [NAN] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))   # step-down: never below an earlier one
        out[i] = running
    return out


def benjamini_hochberg(pvalues: Sequence[float]) -> list[float]:
    """BH adjusted p-values (scipy.stats.false_discovery_control); NaNs stay NaN."""
    idx = [i for i, p in enumerate(pvalues) if not math.isnan(p)]
    out = [NAN] * len(pvalues)
    if idx:
        adjusted = sps.false_discovery_control([pvalues[i] for i in idx], method="bh")
        for i, p in zip(idx, adjusted):
            out[i] = float(p)
    return out


# ----------------------------------------------------------------------------- cells

def _by_cell(study: Study, rows: list[dict]) -> list[list[dict]]:
    per = len(rows) // max(1, len(study.cells))
    return [rows[i * per:(i + 1) * per] for i in range(len(study.cells))]


def counterpart(study: Study, cell: Cell, levels: dict) -> Cell | None:
    """The cell with ``cell``'s levels except those in ``levels``."""
    want = {**dict(cell.factors), **levels}
    for other in study.cells:
        if dict(other.factors) == want:
            return other
    return None


def _confidence(study: Study) -> float:
    return float(study.configs[0]["experiment"]["confidence"]) if study.configs else 0.95


def summarize_cells(study: Study, rows: list[dict]) -> list[dict]:
    """One row per cell: its levels, describe() of every metric, and the paired
    comparison with its baseline counterpart (BH adjusted over the study)."""
    groups = _by_cell(study, rows)
    confidence = _confidence(study)
    baseline = (study.comparisons or {}).get("baseline")
    summary = []
    for cell, group, cfg in zip(study.cells, groups, study.configs):
        out: dict[str, Any] = {"cell": cell.index, **{f: _text(v) for f, v in cell.factors},
                               "team": cfg["team"]["name"], "model": cfg["trust"]["model"],
                               "terrain": cfg["terrain"]["name"], "n_runs": len(group), "confidence": confidence}
        base = counterpart(study, cell, baseline) if baseline else None
        out["baseline_cell"] = base.index if base is not None and base.index != cell.index else None
        for metric in study.metrics:
            for key, value in describe([r.get(metric) for r in group], confidence).items():
                out[f"{metric}_{key}"] = value
            if out["baseline_cell"] is not None:
                b = groups[base.index]
                result = paired({r["run"]: r.get(metric) for r in group}, {r["run"]: r.get(metric) for r in b},
                                confidence)
            else:
                result = dict.fromkeys(PAIRED_NAMES, NAN)
            for key in PAIRED_NAMES[:-1]:
                out[f"{metric}_{key}"] = result[key]
            out[f"{metric}_p_bh"] = NAN
        summary.append(out)
    keys = [(i, m) for i, row in enumerate(summary) for m in study.metrics]
    adjusted = benjamini_hochberg([summary[i][f"{m}_p_paired"] for i, m in keys])
    for (i, m), p in zip(keys, adjusted):
        summary[i][f"{m}_p_bh"] = p
    return summary


def _text(value: Any) -> Any:
    import json
    return value if isinstance(value, (str, int, float)) and not isinstance(value, bool) else json.dumps(value)


def summary_columns(study: Study, summary: list[dict]) -> list[str]:
    head = ["cell", *study.factors]
    head += [c for c in ("team", "model", "terrain") if c not in head]
    head += ["n_runs", "confidence", "baseline_cell"]
    return head + [f"{m}_{s}" for m in study.metrics
                   for s in ("n", "mean", "std", "ci_half", "ci_low", "ci_high") + PAIRED_NAMES]


# ----------------------------------------------------------------------------- claims

def claim_text(claim: dict) -> str:
    side = ", ".join(f"{k}={v}" for k, v in claim["side"].items())
    than = ", ".join(f"{k}={v}" for k, v in claim["than"].items())
    per = f" per {', '.join(claim['per'])}" if claim["per"] else ""
    return f"{claim['metric']} {claim['direction']} for {side} than for {than}{per}"


def test_claims(study: Study, rows: list[dict]) -> list[dict]:
    """One test per claim and combination of its ``per`` levels; Holm over all."""
    groups = _by_cell(study, rows)
    confidence = _confidence(study)
    tests = []
    for index, claim in enumerate(study.claims):
        alternative = "greater" if claim["direction"] == "higher" else "less"
        for cell in study.cells:
            if any(cell.level(k) != v for k, v in claim["side"].items()):
                continue
            other = counterpart(study, cell, claim["than"])
            metric = claim["metric"]
            a = {r["run"]: r.get(metric) for r in groups[cell.index]}
            b = {r["run"]: r.get(metric) for r in groups[other.index]}
            result = paired(a, b, confidence, alternative)
            tests.append({"claim": index, "text": claim_text(claim), "metric": metric, "direction": claim["direction"],
                          "where": ", ".join(f"{p}={_text(cell.level(p))}" for p in claim["per"]) or "all",
                          "cell": cell.index, "than_cell": other.index, "n_pairs": result["n_pairs"],
                          "mean": describe(a.values())["mean"], "than_mean": describe(b.values())["mean"],
                          "diff": result["diff"], "diff_ci_low": result["diff_ci_low"],
                          "diff_ci_high": result["diff_ci_high"], "dz": result["dz"],
                          "p_one_sided": result["p_paired"]})
    alpha = 1.0 - confidence
    for test, p in zip(tests, holm([t["p_one_sided"] for t in tests])):
        sign_ok = test["diff"] > 0 if test["direction"] == "higher" else test["diff"] < 0
        test["p_holm"] = p
        test["holds"] = bool(not math.isnan(p) and p < alpha and sign_ok)
    return tests


# ----------------------------------------------------------------------------- Markdown

def summary_markdown(study: Study, summary: list[dict], tests: list[dict]) -> str:
    lines = [f"## Study summary: {study.path.name}", ""]
    if study.raw.get("description"):
        lines += [str(study.raw["description"]).strip(), ""]
    lines += [f"{len(study.cells)} cells x {study.runs} runs, seed {study.seed}; factors: "
              f"{', '.join(study.factors) or 'none'}. Mean and {int(_confidence(study) * 100)}% CI half-width.", ""]
    head = ["cell", *study.factors] + [m for m in study.metrics]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in summary:
        cells = [str(row["cell"])] + [str(row[f]) for f in study.factors]
        cells += [f"{format_number(row[f'{m}_mean'])} ± {format_number(row[f'{m}_ci_half'])}" for m in study.metrics]
        lines.append("| " + " | ".join(cells) + " |")
    baseline = (study.comparisons or {}).get("baseline")
    if baseline:
        label = ", ".join(f"{k}={v}" for k, v in baseline.items())
        lines += ["", f"### Paired differences against {label} (Benjamini-Hochberg adjusted p)", ""]
        head = ["cell", *study.factors] + study.metrics
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in summary:
            if row["baseline_cell"] is None:
                continue
            cells = [str(row["cell"])] + [str(row[f]) for f in study.factors]
            cells += [f"{format_number(row[f'{m}_diff'])} [{format_number(row[f'{m}_diff_ci_low'])}, "
                      f"{format_number(row[f'{m}_diff_ci_high'])}] p={format_p(row[f'{m}_p_bh'])}"
                      for m in study.metrics]
            lines.append("| " + " | ".join(cells) + " |")
    if tests:
        lines += ["", "### Claims (paired one-sided t-test, Holm adjusted over the study's claims)", "",
                  "| claim | where | mean | than | difference [95% CI] | d_z | p | p Holm | holds |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for t in tests:
            lines.append(f"| {t['text']} | {t['where']} | {format_number(t['mean'])} | {format_number(t['than_mean'])} | "
                         f"{format_number(t['diff'])} [{format_number(t['diff_ci_low'])}, "
                         f"{format_number(t['diff_ci_high'])}] | {format_number(t['dz'])} | "
                         f"{format_p(t['p_one_sided'])} | {format_p(t['p_holm'])} | {'yes' if t['holds'] else 'no'} |")
    return "\n".join(lines) + "\n"
