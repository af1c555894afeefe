"""The evaluation report: one self-contained HTML file (figures embedded as base64 PNG).

Built from :class:`~sheris.evaluation.runfile.EvaluationRun` objects (a run just simulated or
one loaded from its file: the same object), their series and metrics. For each trajectory: the
tip path in the eye (3-D, with the retina, lens and light pipe, and a
zoomed view of reference against simulated tip), tracking and RCM errors over time, clearances
over time, and true against estimated forces; at the top, the summary table with the
performance goals checked.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

#: The performance goals of the simulated evaluation (issue 5), checked in the summary.
GOALS = {"tip RMS [um]": 20.0, "RCM max [um]": 50.0, "violations": 0}


def _figure_png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _eye_axes(ax, eye):
    """The retina sphere, lens ellipsoid, light pipe and trocars in the eye frame (mm)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    sph = np.stack((np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)))
    R = eye.radius * 1e3
    ax.plot_wireframe(*(R * sph), color="0.8", linewidth=0.4,
                      label=f"eye sphere (retina), radius {R:.3g} mm")
    lc = (eye.lens_centre_in_base - eye.centre_in_base) * 1e3
    ax.plot_wireframe(*(sph * (eye.lens_semi_axes * 1e3)[:, None, None] + lc[:, None, None]),
                      color="tab:cyan", linewidth=0.4, label="lens (keep-out ellipsoid)")
    a = (eye.light_pipe_trocar_in_base - eye.centre_in_base) * 1e3
    b = (eye.light_pipe_tip_in_base - eye.centre_in_base) * 1e3
    ax.plot(*np.stack((a, b)).T, color="tab:orange", linewidth=3, label="light pipe")
    t = eye.instrument_trocar_in_eye * 1e3
    ax.scatter(*t, color="k", s=20, label="instrument trocar (RCM)")


def _few_ticks(ax, n: int = 4) -> None:
    """At most ``n`` ticks per axis of a 3-D plot, small labels: they stay apart when zoomed."""
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(n))
    ax.tick_params(labelsize=7, pad=1)


def _path_figure(robot, s, name):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _eye_axes(ax, robot.eye)
    k = max(1, len(s.t) // 2000)
    ref, tip = s.reference_in_eye[::k] * 1e3, s.tip_in_eye[::k] * 1e3
    ax.plot(*ref.T, "--", color="tab:blue", label="reference tip path")
    ax.plot(*tip.T, color="tab:red", linewidth=1, label="simulated tip path")
    ax.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]",
           title=f"{name}: tip path in the eye (frame E, origin at the eye centre)")
    _few_ticks(ax, 5)
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize=7, bbox_to_anchor=(-0.05, 1.0))
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    # relative to the path's centre, so the tick labels stay short at any zoom
    span = np.ptp(ref, axis=0).max() / 2 + 0.1
    mid = (ref.max(axis=0) + ref.min(axis=0)) / 2 + 0.0  # + 0.0: no "-0.00" in the title
    mid = np.where(np.abs(mid) < 5e-3, 0.0, mid)
    ax2.plot(*(ref - mid).T, "--", color="tab:blue", label="reference tip path")
    ax2.plot(*(tip - mid).T, color="tab:red", linewidth=1, label="simulated tip path")
    ax2.set(xlabel="x − x₀ [mm]", ylabel="y − y₀ [mm]", zlabel="z − z₀ [mm]",
            xlim=(-span, span), ylim=(-span, span), zlim=(-span, span),
            title=f"zoom on the path, about its centre\n(x₀, y₀, z₀) = "
                  f"({mid[0]:.2f}, {mid[1]:.2f}, {mid[2]:.2f}) mm in E")
    _few_ticks(ax2)
    ax2.set_box_aspect((1, 1, 1))
    ax2.legend(loc="upper left", fontsize=7)
    return _figure_png(fig)


def _log_axis(ax, bottom: float) -> None:
    """A log axis with labels on the decades only (no "6×10⁰" minor labels)."""
    from matplotlib.ticker import LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.set_ylim(bottom=bottom)
    ax.yaxis.set_major_locator(LogLocator(base=10))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _legend(ax) -> None:
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _time_figure(s, config, robot):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(5, 1, figsize=(12, 12), sharex=True)
    t = s.t
    floor = 1e-4  # lower limit of the log axes: exact tracking would be -inf
    ax = axes[0]
    pos = s.position_error * 1e6
    ax.plot(t, np.maximum(pos, floor), color="tab:blue", label="tip position error")
    rms = float(np.sqrt(np.mean(pos ** 2)))
    ax.axhline(rms, color="tab:blue", linestyle="--", linewidth=0.8,
               label=f"its RMS over the run: {rms:.3g} µm")
    ax.axhline(GOALS["tip RMS [um]"], color="k", linestyle=":",
               label=f"performance goal for the RMS: {GOALS['tip RMS [um]']:g} µm")
    _log_axis(ax, floor)
    ax.set_ylabel("position error [µm]")
    ax.set_title("tracking: the simulated tip against the reference at the same instant "
                 f"(log axes; values below {floor:g} drawn on the axis)")
    _legend(ax)
    ax = axes[1]
    ax.plot(t, np.maximum(s.direction_error * 1e3, floor), color="tab:green",
            label="tip direction error\n(angle to the reference direction)")
    _log_axis(ax, floor)
    ax.set_ylabel("direction error [mrad]")
    _legend(ax)
    ax = axes[2]
    ax.plot(t, np.maximum(s.rcm_error * 1e6, floor), color="tab:purple",
            label="RCM error (trocar to shaft line)")
    ax.axhline(config.rcm_tolerance * 1e6, color="tab:purple", linestyle=":",
               label=f"controller's RCM tolerance\n(its constraint): {config.rcm_tolerance * 1e6:g} µm")
    ax.axhline(GOALS["RCM max [um]"], color="k", linestyle=":",
               label=f"performance goal for the max: {GOALS['RCM max [um]']:g} µm")
    _log_axis(ax, floor)
    ax.set_ylabel("RCM error [µm]")
    _legend(ax)
    ax = axes[3]
    limits = ((s.retina, robot.eye.retina_margin, "tab:blue",
               "retina depth (snake axis inside the sphere)", "retina margin"),
              (s.lens, config.lens_clearance, "tab:orange",
               "lens gap (tool surface to lens)", "lens clearance"),
              (s.light_pipe, config.light_pipe_clearance, "tab:green",
               "light-pipe gap (surface to surface)", "light-pipe clearance"))
    for values, limit, color, label, limit_label in limits:
        ax.plot(t, values * 1e3, color=color, label=label)
        ax.axhline(limit * 1e3, color=color, linestyle=":",
                   label=f"{limit_label} (limit): {limit * 1e3:g} mm")
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("clearance [mm]")
    ax.set_title("clearances (must stay above their dotted limits)")
    _legend(ax)
    ax = axes[4]
    ax.plot(t, s.tip_force_estimate * 1e3, color="tab:green", alpha=0.5, linewidth=0.6,
            label="tip force, estimated from the FBG")
    ax.plot(t, s.tip_force * 1e3, color="tab:green", label="tip force, true (simulation)")
    ax.plot(t, s.sclera_force_estimate * 1e3, color="tab:brown", alpha=0.5, linewidth=0.6,
            label="sclera force, estimated from the FBG")
    ax.plot(t, s.sclera_force * 1e3, color="tab:brown", label="sclera force, true (simulation)")
    ax.set_ylabel("force magnitude [mN]")
    ax.set_title("forces: true against estimated (gaps: no estimate)")
    ax.set_xlabel("time [s]")
    ax.set_xlim(t[0], t[-1])
    _legend(ax)
    fig.tight_layout()
    return _figure_png(fig)


def _cell(key, value) -> str:
    if isinstance(value, str):
        return html.escape(value)
    goal = GOALS.get(key)
    text = f"{value:.3g}" if isinstance(value, float) else str(value)
    if goal is None:
        return text
    ok = value <= goal
    return f'<span class="{"pass" if ok else "fail"}">{text}</span>'


def summary_table(rows: list[dict]) -> str:
    """The summary table (HTML) of the metrics' rows, each goal's cell marked pass or fail."""
    keys = list(rows[0])
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_cell(k, r[k])}</td>" for k in keys) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


#: The metrics the ideal / plant comparison shows side by side.
COMPARED = ("tip RMS [um]", "tip max [um]", "dir RMS [mrad]", "RCM max [um]", "retina min [mm]",
            "lens min [mm]", "sclera F max [mN]", "tip F max [mN]", "violations")


def comparison_table(ideal_rows: list[dict], plant_rows: list[dict], plant: str) -> str:
    """The ideal and the ``plant`` runs of the same trajectories side by side (HTML): per
    metric of :data:`COMPARED` two columns, ideal then plant, each goal's cell marked."""
    if [r["trajectory"] for r in ideal_rows] != [r["trajectory"] for r in plant_rows]:
        raise ValueError("ideal_rows: expected the plant rows' trajectories in their order")
    label = html.escape(plant)
    head = ("<tr><th rowspan='2'>trajectory</th>"
            + "".join(f"<th colspan='2'>{html.escape(k)}</th>" for k in COMPARED) + "</tr><tr>"
            + f"<th>ideal</th><th>{label}</th>" * len(COMPARED) + "</tr>")
    body = "".join(
        f"<tr><td>{html.escape(a['trajectory'])}</td>"
        + "".join(f"<td>{_cell(k, a[k])}</td><td>{_cell(k, b[k])}</td>" for k in COMPARED)
        + "</tr>" for a, b in zip(ideal_rows, plant_rows))
    return f"<table>{head}{body}</table>"


def write_report(path, robots, runs, series_list, metrics_list, *, title: str,
                 notes: str = "", ideal_metrics=None, plant: str = "ideal") -> Path:
    """Write the HTML report of ``runs`` to ``path``; returns the path. ``robots``: one robot
    for all runs, or a sequence of one per run (each run's eye is drawn). ``ideal_metrics``:
    the same trajectories on the ideal plant when ``runs`` ran on ``plant`` (a realistic one):
    the summary then shows both side by side."""
    import matplotlib

    matplotlib.use("Agg")
    path = Path(path)
    runs = list(runs)
    robots = list(robots) if isinstance(robots, (list, tuple)) else [robots] * len(runs)
    if not len(robots) == len(runs) == len(series_list) == len(metrics_list):
        raise ValueError(f"runs: expected as many robots, series and metrics as runs (got "
                         f"{len(robots)}, {len(series_list)}, {len(metrics_list)} for "
                         f"{len(runs)} runs)")
    rows = [m.row() for m in metrics_list]
    comparison = ""
    if ideal_metrics is not None:
        ideal_rows = [m.row() for m in ideal_metrics]
        comparison = (f"<h2>Ideal and {html.escape(plant)} plant side by side</h2><p>The same "
                      f"trajectories, controller and seed on the ideal plant (perfect, "
                      f"docs/plant.md) and on the {html.escape(plant)} plant; the figures "
                      f"below are the {html.escape(plant)} runs.</p>"
                      + comparison_table(ideal_rows, rows, plant))
    sections = []
    for robot, res, s, m in zip(robots, runs, series_list, metrics_list):
        traj = res.trajectory
        v = ", ".join(f"{k}: {n}" for k, n in m.violations.items())
        st = ", ".join(f"{k}: {n}" for k, n in m.statuses.items())
        sections.append(
            f"<h2>{html.escape(traj.name)}</h2><p>{html.escape(traj.description)}; "
            f"{traj.duration:.1f} s; segments: {html.escape(', '.join(traj.segment_labels))}.</p>"
            f"<p>Violations by constraint: {v}. Controller cycles by status: {st}.</p>"
            f'<img src="data:image/png;base64,{_path_figure(robot, s, traj.name)}">'
            f'<img src="data:image/png;base64,{_time_figure(s, res.config, robot)}">')
    style = ("body{font-family:sans-serif;margin:2em;max-width:1200px}"
             "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;"
             "padding:3px 6px;text-align:right}th{background:#eee}.pass{color:#070}"
             ".fail{color:#b00;font-weight:bold}img{max-width:100%}")
    goals = ", ".join(f"{k} &le; {v}" for k, v in GOALS.items())
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
           f"</title><style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
           f"<p>{notes}</p><h2>Summary{'' if ideal_metrics is None else ': ' + html.escape(plant) + ' plant'}</h2>"
           f"<p>Goals: {goals} (green: met).</p>"
           f"{summary_table(rows)}{comparison}{''.join(sections)}</body></html>")
    path.write_text(doc, encoding="utf-8")
    return path
