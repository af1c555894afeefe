"""The cooperative evaluation's report: one self-contained HTML file (figures as base64 PNG).

Built from :class:`~sheris.evaluation.cooperative.CooperativeRun` objects and their
:class:`~sheris.evaluation.cooperative.CooperativeMetrics` (``sheris evaluate --mode
cooperative``): at the top the table of every run (each trajectory with and without the
adaptive sclera-force term) with the issue's targets marked; per trajectory the true sclera
force against time for both runs with the bound and the warning levels, and the tremor spectrum
at the hand (referred to the tip) against the tip's deviation from the intended path, the
8-12 Hz tremor band marked.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from .cooperative import welch_spectrum
from .report import _figure_png, _legend
from .surgeon import TREMOR_BAND

#: The issue's targets on a run's row: (limit, "max" or "min", for which runs).
TARGETS = {"above bound [%]": (1.0, "max", "on"), "max / bound": (1.5, "max", "on"),
           "tremor attenuation [dB]": (20.0, "min", "all"), "RCM max [um]": (50.0, "max", "all"),
           "violations": (0, "max", "all")}


def _cell(key, value, adaptive: str) -> str:
    if isinstance(value, str):
        return html.escape(value)
    text = str(value) if isinstance(value, int) else f"{value:.3g}"
    target = TARGETS.get(key)
    if key == "above bound [%]" and adaptive != "on":
        ok = value > 0.0  # without the term the runs must exceed the bound (or prove nothing)
    elif target is None or (target[2] == "on" and adaptive != "on"):
        return text
    else:
        limit, kind, _ = target
        ok = value <= limit if kind == "max" else value >= limit
    return f'<span class="{"pass" if ok else "fail"}">{text}</span>'


def cooperative_table(metrics) -> str:
    """The table (HTML) of the runs' rows, each target's cell marked pass or fail (the sclera
    targets on the runs with the term on; the runs without it must exceed the bound: their
    "above bound" is marked pass when above 0)."""
    rows = [m.row() for m in metrics]
    keys = list(rows[0])
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_cell(k, r[k], r['adaptive'])}</td>" for k in keys)
                   + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def sclera_figure(runs):
    """|F_s| (true, mN) against time (s) of a trajectory's runs (on and off), with the bound
    and the caution and warning levels as lines, and the cue level of the run with the term
    on, on a second axis."""
    import matplotlib.pyplot as plt

    c = runs[0].cooperative
    fig, (ax, cue) = plt.subplots(2, 1, figsize=(12, 6), sharex=True,
                                  gridspec_kw={"height_ratios": (3, 1)})
    colors = {True: "tab:green", False: "tab:red"}
    for run in runs:
        ax.plot(run.t, np.linalg.norm(run.sclera_force, axis=1) * 1e3,
                color=colors[run.adaptive], linewidth=1,
                label=f"adaptive sclera-force term {'on' if run.adaptive else 'off'}")
    bound = c.sclera_bound * 1e3
    ax.axhline(bound, color="k", linestyle="-", linewidth=1,
               label=f"bound ('over', cue 3): {bound:g} mN")
    ax.axhline(c.warning_fraction * bound, color="tab:orange", linestyle="--", linewidth=1,
               label=f"warning level (cue 2): {c.warning_fraction * bound:g} mN")
    ax.axhline(c.caution_fraction * bound, color="tab:olive", linestyle=":", linewidth=1,
               label=f"caution level (cue 1): {c.caution_fraction * bound:g} mN")
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("sclera force |F_s| [mN]")
    ax.set_title(f"{runs[0].name}: the true sclera force (simulation) with and without the term")
    _legend(ax)
    for run in runs:
        if run.adaptive:
            cue.step(run.t, run.levels, where="post", color=colors[True],
                     label="cue level, term on\n(from the FBG estimate)")
    cue.set_yticks([0, 1, 2, 3], ["ok", "caution", "warning", "over"])
    cue.set_ylim(-0.3, 3.3)
    cue.set_ylabel("warning level")
    cue.set_xlabel("time [s]")
    cue.set_xlim(runs[0].t[0], runs[0].t[-1])
    _legend(cue)
    fig.tight_layout()
    return fig


def tremor_figure(run):
    """The power spectral density (µm²/Hz, log) of the hand's tremor referred to the tip and of
    the tip's deviation from the intended path against frequency (Hz), the tremor band
    shaded, with the attenuation in it."""
    import matplotlib.pyplot as plt

    dt = run.config.timestep
    f, hand = welch_spectrum(run.tremor, dt)
    _, tip = welch_spectrum(run.tip_in_eye - run.intended_in_eye, dt)
    inside = (f >= TREMOR_BAND[0]) & (f <= TREMOR_BAND[1])
    db = 10.0 * np.log10(hand[inside].sum() / tip[inside].sum())
    fig, ax = plt.subplots(figsize=(12, 4))
    floor = 1e-12
    keep = (f > 0) & (f <= 40.0)
    ax.semilogy(f[keep], np.maximum(hand[keep] * 1e12, floor), color="tab:purple",
                label="hand tremor, referred to the tip")
    ax.semilogy(f[keep], np.maximum(tip[keep] * 1e12, floor), color="tab:blue",
                label="tip deviation from the intended path")
    ax.axvspan(*TREMOR_BAND, color="tab:orange", alpha=0.2,
               label=f"tremor band {TREMOR_BAND[0]:g}-{TREMOR_BAND[1]:g} Hz: "
                     f"attenuation {db:.1f} dB")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("power spectral density [µm²/Hz]")
    ax.set_title(f"{run.name} (term {'on' if run.adaptive else 'off'}): tremor at the hand "
                 "against the tip (Welch, 1 s Hann segments, sum over x, y, z)")
    ax.set_xlim(0.0, 40.0)
    _legend(ax)
    fig.tight_layout()
    return fig


def write_cooperative_report(path, runs, metrics, *, title: str, notes: str = "") -> Path:
    """Write the HTML report of the cooperative ``runs`` (with their ``metrics``, in order;
    each trajectory's runs next to each other) to ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    runs, metrics = list(runs), list(metrics)
    if not runs or len(runs) != len(metrics):
        raise ValueError(f"runs: expected one or more runs and their metrics (got {len(runs)} "
                         f"runs, {len(metrics)} metrics)")
    by_name: dict[str, list] = {}
    for run, m in zip(runs, metrics):
        by_name.setdefault(run.name, []).append((run, m))
    sections = []
    for name, pairs in by_name.items():
        text = "; ".join(
            f"term {'on' if m.adaptive else 'off'}: above the bound {m.time_above_bound:.1%} "
            f"of the run, max {m.sclera_force_max * 1e3:.1f} mN; refused estimates "
            f"{m.refused_cycles} cycles; violations "
            + ", ".join(f"{k}: {n}" for k, n in m.violations.items())
            for _, m in pairs)
        shown = next((r for r, _ in pairs if r.adaptive), pairs[0][0])
        sections.append(
            f"<h2>{html.escape(name)}</h2><p>{html.escape(text)}.</p>"
            f'<img alt="sclera force against time" '
            f'src="data:image/png;base64,{_figure_png(sclera_figure([r for r, _ in pairs]))}">'
            f'<img alt="tremor spectrum" '
            f'src="data:image/png;base64,{_figure_png(tremor_figure(shown))}">')
    style = ("body{font-family:sans-serif;margin:2em;max-width:1200px}"
             "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;"
             "padding:3px 6px;text-align:right}th{background:#eee}.pass{color:#070}"
             ".fail{color:#b00;font-weight:bold}img{max-width:100%}")
    c = runs[0].cooperative
    goals = (f"term on: above the bound ({c.sclera_bound * 1e3:g} mN) &lt; 1 % of the run, max "
             "&le; 1.5&times; the bound; every run: tremor attenuation &ge; 20 dB in the "
             "8-12 Hz band, RCM max &le; 50 µm, no violations; term off: exceeds the bound")
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
           f"</title><style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
           f"<p>{notes}</p><h2>Summary</h2><p>Targets: {goals} (green: met).</p>"
           f"{cooperative_table(metrics)}{''.join(sections)}</body></html>")
    path = Path(path)
    path.write_text(doc, encoding="utf-8")
    return path
