"""The study report: one self-contained HTML file (figures embedded), from the aggregates of
:mod:`sheris.study.aggregate` and the runs' records. The failure rates with their intervals,
the metrics' distributions (histograms against the goals), the rates per run label, the
sensitivity table and the worst runs with the commands that open them.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from ..evaluation.report import _figure_png
from .record import GOALS, METRICS

#: Display scale and unit of each SI unit.
_DISPLAY = {"m": (1e6, "µm"), "rad": (1e3, "mrad"), "N": (1e3, "mN"), "samples": (1, "samples"),
            "cycles": (1, "cycles"), "dB": (1, "dB"), "fraction": (100, "%"),
            "ratio": (1, "× bound")}
#: The histograms: those of the metrics the study's runs have, in this order.
_PLOTTED = ("tip_rms", "rcm_max", "violations", "lens_min", "retina_min",
            "tip_force_error_max", "tip_rms_intended", "tremor_attenuation",
            "sclera_above_bound", "sclera_over_bound")


def _fmt(x, scale=1.0) -> str:
    return "-" if x is None else f"{x * scale:.4g}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _histograms(records, names) -> str:
    import matplotlib.pyplot as plt

    rows = (len(names) + 2) // 3
    fig, axes = plt.subplots(rows, 3, figsize=(13, 3.25 * rows), squeeze=False)
    for ax in axes.ravel()[len(names):]:
        ax.set_axis_off()
    for ax, name in zip(axes.ravel(), names):
        unit, _, text = METRICS[name]
        scale, shown = _DISPLAY[unit]
        x = np.array([r["metrics"][name] for r in records
                      if r.get("metrics") and r["metrics"].get(name) is not None], dtype=float)
        if len(x):
            ax.hist(x * scale, bins=min(40, max(5, len(x) // 5)), color="tab:blue", alpha=0.8)
        for goal in GOALS.values():
            if goal.metric == name:
                ax.axvline(goal.limit * scale, color="k", linestyle=":",
                           label=f"goal: {'>=' if goal.at_least else '<='} "
                           f"{goal.limit * scale:g}")
                ax.legend(fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(f"{text} [{shown}]", fontsize=7)
        ax.set_ylabel("runs", fontsize=8)
    fig.tight_layout()
    return _figure_png(fig)


def _rates_figure(summary) -> str:
    import matplotlib.pyplot as plt

    labels = list(summary["by_label"])
    goals = [*summary["goals"], "any"]
    fig, ax = plt.subplots(figsize=(12, 3.8))
    width = 0.8 / len(goals)
    for i, g in enumerate(goals):
        rates = [summary["by_label"][lb]["failure_rates"].get(g, _NOT_SCORED) for lb in labels]
        y = np.array([np.nan if r["rate"] is None else 100 * r["rate"] for r in rates])
        lo = np.array([0 if r["low"] is None else 100 * r["low"] for r in rates])
        hi = np.array([0 if r["high"] is None else 100 * r["high"] for r in rates])
        x = np.arange(len(labels)) + (i - (len(goals) - 1) / 2) * width
        ax.bar(x, y, width, label=f"fails {g}", alpha=0.8)
        ax.errorbar(x, y, yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)], fmt="none",
                    color="k", capsize=2, linewidth=0.8)
    ax.set_xticks(np.arange(len(labels)), [lb.replace("_", " ") for lb in labels], fontsize=8)
    ax.set_ylabel("failure rate [%]")
    ax.set_ylim(0, 100)
    ax.set_title(f"failure rate per run label and goal, {summary['confidence']:.0%} "
                 "Clopper–Pearson intervals")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return _figure_png(fig)


_NOT_SCORED = {"rate": None, "low": None, "high": None}


def _scatter(summary, records, params, metric: str) -> str | None:
    """``metric`` against the parameter of the strongest rank correlation with it."""
    import matplotlib.pyplot as plt

    unit, _, _ = METRICS[metric]
    scale, shown = _DISPLAY[unit]
    best = None
    for p, row in summary["sensitivity"].items():
        s = row.get(metric)
        if s is not None and (best is None or abs(s["rho"]) > abs(best[1]["rho"])):
            best = (p, s)
    if best is None:
        return None
    p, s = best
    x = np.array([np.nan if v is None else v for v in params[p]], dtype=float)
    y = np.array([np.nan if r.get("metrics") is None or r["metrics"].get(metric) is None
                  else r["metrics"][metric] * scale for r in records], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.scatter(x, y, s=8, alpha=0.6)
    for goal in GOALS.values():
        if goal.metric == metric:
            ax.axhline(goal.limit * scale, color="k", linestyle=":", label="goal")
            ax.legend(fontsize=7)
    ax.set(xlabel=p, ylabel=f"{metric} [{shown}]",
           title=f"{metric} against {p} (Spearman rho {s['rho']:+.2f})")
    fig.tight_layout()
    return _figure_png(fig)


def _rates_table(group) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(g)}</td><td>{r['failures']} / {r['runs']}</td>"
        f"<td>{_pct(r['rate'])}</td><td>{_pct(r['low'])} – {_pct(r['high'])}</td></tr>"
        for g, r in group["failure_rates"].items())
    return ("<table><tr><th>goal</th><th>failures / runs</th><th>rate</th>"
            f"<th>interval</th></tr>{rows}</table>")


def _metrics_table(group) -> str:
    rows = []
    for name, d in group["metrics"].items():
        unit, worse, text = METRICS[name]
        scale, shown = _DISPLAY[unit]
        if d is None:
            rows.append(f"<tr><td>{name}</td><td colspan=5>no value</td></tr>")
            continue
        rows.append(f"<tr><td title='{html.escape(text)}'>{name} [{shown}]</td>"
                    f"<td>{_fmt(d['median'], scale)}</td><td>{_fmt(d['p95'], scale)}</td>"
                    f"<td>{_fmt(d['worst'], scale)}</td><td>{html.escape(d['worst_run'])}</td>"
                    f"<td>{worse}</td></tr>")
    return ("<table><tr><th>metric</th><th>median</th><th>p95 (worse side)</th><th>worst</th>"
            f"<th>worst run</th><th>worse is</th></tr>{''.join(rows)}</table>")


def _sensitivity_table(summary) -> str:
    sens = summary["sensitivity"]
    if not sens:
        return "<p>No parameter is varied.</p>"
    targets = list(next(iter(sens.values())))
    head = "".join(f"<th>{html.escape(t)}</th>" for t in targets)
    rows = []
    for p, row in sens.items():
        cells = []
        for t in targets:
            s = row[t]
            if s is None:
                cells.append("<td>-</td>")
                continue
            a = min(1.0, abs(s["rho"]))
            color = f"rgba({'200,40,40' if s['rho'] > 0 else '40,80,200'},{a:.2f})"
            cells.append(f"<td style='background:{color}' title='p = {s['p']:.2g}, n = "
                         f"{s['n']}'>{s['rho']:+.2f}</td>")
        rows.append(f"<tr><td>{html.escape(p)}</td>{''.join(cells)}</tr>")
    return f"<table><tr><th>parameter</th>{head}</tr>{''.join(rows)}</table>"


def write_report(path, study, summary, records, commands, notes: str = "") -> Path:
    """Write the study's HTML report to ``path``; returns the path."""
    import matplotlib

    from .aggregate import parameter_columns

    matplotlib.use("Agg")
    path = Path(path)
    records = sorted(records, key=lambda r: (r["sample"], study.labels.index(r["label"])))
    figures = []
    if any(r.get("metrics") for r in records):
        figures.append(_histograms(records, [m for m in _PLOTTED if m in summary["metrics"]]))
        figures.append(_rates_figure(summary))
        params = parameter_columns(study, records)
        for metric in ("tip_rms", "sclera_over_bound"):
            scatter = _scatter(summary, records, params, metric) \
                if metric in summary["metrics"] else None
            if scatter:
                figures.append(scatter)
    imgs = "".join(f'<img src="data:image/png;base64,{f}">' for f in figures)
    per_label = "".join(f"<h3>{html.escape(lb)}</h3>{_rates_table(g)}"
                        for lb, g in summary["by_label"].items())
    varied = "".join(f"<li><code>{html.escape(v.field)}</code>: {v.distribution.kind}, "
                     f"{v.distribution.apply}</li>" for v in study.vary) or "<li>nothing</li>"
    cmds = "".join(f"<li>{html.escape(k)}: <code>{html.escape(c)}</code></li>"
                   for k, c in commands.items())
    errors = "".join(f"<li>{html.escape(e)}</li>" for e in summary["first_errors"])
    goals = ", ".join(f"{g}: {m['metric']} &ge; {m['min']:g}" if "min" in m else
                      f"{g}: {m['metric']} &le; {m['max']:g}" for g, m in summary["goals"].items())
    style = ("body{font-family:sans-serif;margin:2em;max-width:1300px}"
             "table{border-collapse:collapse;font-size:12px;margin-bottom:1em}td,th{border:1px "
             "solid #ccc;padding:3px 6px;text-align:right}th{background:#eee}img{max-width:100%}")
    title = f"sheris study: {study.name}"
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
           f"</title><style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
           f"<p>{html.escape(notes)}</p><p>Varied:</p><ul>{varied}</ul>"
           f"<h2>Failure rates (all runs)</h2><p>Goals (SI units): {goals}. A run that "
           f"could not run fails every goal ({summary['errors']} such runs); a goal counts "
           "the runs scored on it (cooperative runs: tremor, rcm, violations, sclera_time, "
           "sclera_peak; the others: tip_rms, rcm, violations).</p>"
           f"{_rates_table(summary)}<h2>Metrics (all runs)</h2>{_metrics_table(summary)}"
           f"{imgs}<h2>Per run label</h2>{per_label}"
           "<h2>Sensitivity</h2><p>Spearman rank correlation of each varied parameter "
           "(rows) with each goal's failure (1: failed) and each metric (columns); red: "
           "grows with the parameter, blue: falls; hover for the p-value.</p>"
           f"{_sensitivity_table(summary)}<h2>Worst runs</h2><ul>{cmds}</ul>"
           + (f"<h2>Runs that failed to run</h2><ul>{errors}</ul>" if errors else "")
           + "</body></html>")
    path.write_text(doc, encoding="utf-8")
    return path
