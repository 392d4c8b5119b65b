"""DIR/report.html of a sweep: one self-contained page (figures embedded as PNG, app/report.py).

    check         no case failed
    overview      the sweep file, systems, method, seed, what varies and how
    statistics    per metric and system (controller): cases, mean, std, min, 5 %, median, 95 %, max
    figures       per metric: its distribution per system, and the metric against each varied quantity
    worst cases   failed cases first, then the largest `rank_by` (default: the first tip RMS), each with the
                  command that re-runs it alone (its system file is written to DIR/cases/case-<id>/)
    failures      every failed case with its error

Metrics that take one value over all cases (e.g. duration_s) are listed, not plotted; non-finite values
(a settling time that never came, inf) are counted, not plotted.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexsat.cosim.sweep.plan import SweepPlan, write_case_files

from .figures import _png as png_bytes, plt      # figures.py selects matplotlib's Agg backend
from .report import Report


def default_rank_metric(metrics: list[str]) -> str | None:
    tips = [m for m in metrics if m.startswith("tip.") and m.endswith(".rms_m")]
    return tips[0] if tips else (metrics[0] if metrics else None)


def worst_cases(records: dict, metric: str | None, count: int) -> list[dict]:
    """Failed cases (by id), then ok cases by `metric`, largest first; `count` in all."""
    failed = sorted((r for r in records.values() if r["status"] != "ok"), key=lambda r: r["case"])
    ok = [r for r in records.values() if r["status"] == "ok" and metric in r["metrics"]
          and not math.isnan(r["metrics"][metric])]
    ok.sort(key=lambda r: (-r["metrics"][metric], r["case"]))
    return (failed + ok)[:count]


def _metric_names(records: dict) -> list[str]:
    return sorted({m for r in records.values() for m in r["metrics"]})


def _values(records: list[dict], metric: str) -> np.ndarray:
    return np.array([r["metrics"].get(metric, math.nan) for r in records], dtype=float)


def _numeric_columns(records: list[dict]) -> list[str]:
    columns = list(dict.fromkeys(c for r in records for c in r["values"]))
    return [c for c in columns if all(isinstance(r["values"].get(c), (int, float))
                                      and not isinstance(r["values"].get(c), bool) for r in records)]


def metric_figure(ok: list[dict], metric: str, columns: list[str]) -> bytes:
    """The distribution of `metric` per system (histograms) and `metric` against each varied column."""
    systems = sorted({r["system"] for r in ok})
    fig, axes = plt.subplots(1, 1 + len(columns), figsize=(3.2 * (1 + len(columns)), 2.8), squeeze=False)
    axes = axes[0]
    for system in systems:
        mine = [r for r in ok if r["system"] == system]
        y = _values(mine, metric)
        finite = np.isfinite(y)
        if finite.any():
            axes[0].hist(y[finite], bins=min(30, max(5, int(np.sqrt(finite.sum())) + 1)), alpha=0.6,
                         label=system)
        for ax, column in zip(axes[1:], columns):
            x = np.array([r["values"][column] for r in mine], dtype=float)
            ax.plot(x[finite], y[finite], "o", ms=3, alpha=0.7, label=system)
    axes[0].set(xlabel=metric.rsplit(".", 1)[-1], ylabel="cases", title="distribution")
    if len(systems) > 1:
        axes[0].legend(fontsize=7)
    for ax, column in zip(axes[1:], columns):
        ax.set(xlabel=column, ylabel=metric.rsplit(".", 1)[-1])
        ax.xaxis.label.set_fontsize(7)
    fig.suptitle(metric, fontsize=9)
    return png_bytes(fig)


def _draw_text(variation) -> str:
    d = variation.draw
    text = f"{d.kind} {list(d.args)}"
    if d.kind == "normal" and d.truncate != (-math.inf, math.inf):
        text += f" truncated to {list(d.truncate)}"
    return ("factor: " if variation.factor else "") + text


def build_report(plan: SweepPlan, records: dict, out_dir: Path) -> Report:
    spec = plan.spec
    failed = [r for r in records.values() if r["status"] != "ok"]
    ok = [r for r in records.values() if r["status"] == "ok"]
    report = Report(f"flexsat sweep: {spec.path.name if spec.path else 'sweep'}")
    report.check("cases failed", len(failed), 0)
    report.heading("Overview")
    report.paragraph(f"Sweep file {spec.path}; {len(records)} of {len(plan.cases)} cases have a result "
                     f"({len(ok)} ok, {len(failed)} failed). Method {spec.method}, {spec.samples} sample(s) per "
                     f"grid point, seed {spec.seed}; each case's scenario seed is derived from the seed and its "
                     "sample number (docs/sweeps.md).")
    report.table(["system file", "name"], [[str(p), b.name] for p, b in zip(spec.systems, plan.systems)])
    report.table(["varied", "draw", "column in cases.csv"],
                 [[v.key, _draw_text(v), v.column] for v in spec.variations])

    metrics = _metric_names(records)
    systems = sorted({r["system"] for r in ok})
    varying, constant = [], []
    for metric in metrics:
        y = _values(ok, metric)
        y = y[np.isfinite(y)]
        (varying if y.size and np.ptp(y) > 0 else constant).append(metric)
    report.heading("Statistics per metric and system")
    rows = []
    for metric in varying:
        for system in systems:
            y = _values([r for r in ok if r["system"] == system], metric)
            finite = y[np.isfinite(y)]
            if finite.size:
                p5, p50, p95 = np.percentile(finite, [5, 50, 95])
                rows.append([metric, system, f"{finite.size} (+{y.size - finite.size} non-finite)"
                             if finite.size < y.size else str(finite.size), float(finite.mean()),
                             float(finite.std()), float(finite.min()), float(p5), float(p50), float(p95),
                             float(finite.max())])
    report.table(["metric", "system", "cases", "mean", "std", "min", "5 %", "median", "95 %", "max"], rows)
    if constant:
        report.paragraph("The same in every case (not plotted): " + ", ".join(constant) + ".")

    report.heading("Each metric: distribution, and against each varied quantity")
    columns = _numeric_columns(ok)
    for metric in varying:
        report.figure(metric_figure(ok, metric, columns), f"{metric}: histogram per system, then against "
                      + (", ".join(columns) if columns else "nothing (no numeric variation)"))

    rank = spec.rank_by or default_rank_metric(metrics)
    report.heading(f"Worst cases (failed first, then the largest {rank})")
    if spec.rank_by and spec.rank_by not in metrics and ok:
        report.paragraph(f"sweep.rank_by {spec.rank_by!r} is not a metric of the cases; metrics: "
                         + ", ".join(metrics))
    worst_rows = []
    for rec in worst_cases(records, rank, spec.worst):
        folder = out_dir / "cases" / f"case-{rec['case']:05d}"
        system_file = write_case_files(plan, plan.cases[rec["case"]], folder)
        worst_rows.append([rec["case"], rec["system"], rec["status"],
                           rec["metrics"].get(rank, math.nan) if rank else math.nan,
                           ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                                     for k, v in rec["values"].items()),
                           f"flexsat run {system_file} --out {folder / 'run'}"])
    report.table(["case", "system", "status", rank or "metric", "values", "re-run alone"], worst_rows)
    if failed:
        report.heading("Failed cases")
        report.table(["case", "system", "worker", "error"],
                     [[r["case"], r["system"], r["worker"], r["error"]]
                      for r in sorted(failed, key=lambda r: r["case"])])
    return report


def write_report(plan: SweepPlan, records: dict, out_dir) -> Path:
    """DIR/report.html (see the module doc)."""
    out_dir = Path(out_dir)
    return build_report(plan, records, out_dir).write(out_dir / "report.html")
