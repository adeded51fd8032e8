"""Figures and ``report.html`` of a study folder (``mhmr study report DIR``).

Two figures per reported metric: every cell's mean with its CI, and, when the
study compares against a baseline, every cell's paired difference from its
baseline counterpart with the 95% CI of the difference, so one sees at a glance
where an advantage holds (the interval clears zero) and where it does not.
"""
from __future__ import annotations

import datetime as _dt
import html
import math
from pathlib import Path

from mhmr_common.config import ConfigError

from .study_spec import Study

REPORT_NAME = "report.html"


def _figure_rows(summary: list[dict], metric: str, key: str, low: str, high: str):
    labels, values, lo, hi = [], [], [], []
    for row in summary:
        value = row.get(f"{metric}_{key}")
        if value is None or (isinstance(value, float) and math.isnan(value)):
            continue
        labels.append(row["label"])
        values.append(float(value))
        lo.append(float(value) - float(row[f"{metric}_{low}"]) if not math.isnan(row[f"{metric}_{low}"]) else 0.0)
        hi.append(float(row[f"{metric}_{high}"]) - float(value) if not math.isnan(row[f"{metric}_{high}"]) else 0.0)
    return labels, values, lo, hi


def _plot(labels, values, lo, hi, path: Path, xlabel: str, title: str, zero_line: bool) -> Path:
    from . import plots
    figure = plots._new_figure((8.0, max(2.5, 0.32 * len(labels) + 1.2)))
    axes = figure.add_subplot()
    ys = list(range(len(labels)))[::-1]
    colours = []
    for v, l, h in zip(values, lo, hi):
        # an interval clear of zero is coloured by its sign; one that crosses zero is grey
        colours.append("#777777" if not zero_line or (v - l <= 0 <= v + h) else
                       (plots.OKABE_ITO[2] if v > 0 else plots.OKABE_ITO[5]))
    axes.errorbar(values, ys, xerr=[lo, hi], fmt="none", ecolor="black", elinewidth=1.0, capsize=3)
    axes.scatter(values, ys, c=colours, zorder=3, edgecolors="black", linewidths=0.5)
    if zero_line:
        axes.axvline(0.0, color="black", linewidth=0.8, linestyle="--")
    axes.set_yticks(ys, labels, fontsize="small")
    axes.set_xlabel(xlabel)
    axes.set_title(title, fontsize="medium")
    axes.grid(axis="x", alpha=0.3)
    return plots._save(figure, path)


def write_figures(study: Study, summary: list[dict], out: Path) -> list[Path]:
    from .plots import metric_label
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    rows = [{**row, "label": ", ".join(f"{f}={row[f]}" for f in study.factors) or "all"} for row in summary]
    paths = []
    baseline = (study.comparisons or {}).get("baseline")
    for metric in study.metrics:
        labels, values, lo, hi = _figure_rows(rows, metric, "mean", "ci_low", "ci_high")
        if labels:
            paths.append(_plot(labels, values, lo, hi, fig_dir / f"cells_{metric}.png", metric_label(metric),
                               f"{metric.replace('_', ' ')} per cell (mean, CI)", zero_line=False))
        if baseline:
            labels, values, lo, hi = _figure_rows([r for r in rows if r["baseline_cell"] is not None], metric,
                                                  "diff", "diff_ci_low", "diff_ci_high")
            if labels:
                against = ", ".join(f"{k}={v}" for k, v in baseline.items())
                paths.append(_plot(labels, values, lo, hi, fig_dir / f"diff_{metric}.png",
                                   f"difference in {metric_label(metric)}",
                                   f"{metric.replace('_', ' ')}: paired difference from {against} (95% CI)",
                                   zero_line=True))
    return paths


def build_report(study: Study, out: Path, figures: bool = True) -> Path:
    """Rewrite the tables (and figures) from the chunks, then ``report.html``."""
    from . import report as sweep_report
    from .study import status, write_results
    state = status(out)
    if state["chunks_done"] < state["chunks"]:
        raise ConfigError(f"study report: {out} has {state['chunks_done']} of {state['chunks']} chunks; "
                          f"finish it first with `mhmr study run` on the same spec and --out")
    write_results(study, out, figures)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body = [f"<h1>mhmr study report: {html.escape(study.path.name)}</h1>",
            f'<p class="meta">{len(study.cells)} cells x {study.runs} runs, seed {study.seed}. Folder '
            f"<code>{html.escape(str(out))}</code>, report written {now}.</p>",
            sweep_report.markdown_to_html((out / "summary.md").read_text(), heading_shift=1),
            "<details><summary>Every statistic (summary.csv)</summary>", sweep_report._csv_table(out / "summary.csv"),
            "</details>"]
    if (out / "claims.csv").is_file():
        body += ["<details><summary>Every claim test (claims.csv)</summary>",
                 sweep_report._csv_table(out / "claims.csv"), "</details>"]
    body.append("<h2>Figures</h2>")
    for path in sorted((out / "figures").glob("*.png")):
        body.append(f'<figure id="{html.escape(path.stem)}"><img src="{sweep_report.data_uri(path)}" '
                    f'alt="{html.escape(path.stem)}"><figcaption><code>figures/{html.escape(path.name)}</code>'
                    "</figcaption></figure>")
    body += ["<h2>Spec</h2>", f"<pre>{html.escape((out / 'study.yaml').read_text())}</pre>"]
    return sweep_report.write_page(out, f"mhmr study report: {study.path.name}", body)
