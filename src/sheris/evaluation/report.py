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
    ax.plot_wireframe(*(R * sph), color="0.8", linewidth=0.4)
    lc = (eye.lens_centre_in_base - eye.centre_in_base) * 1e3
    ax.plot_wireframe(*(sph * (eye.lens_semi_axes * 1e3)[:, None, None] + lc[:, None, None]),
                      color="tab:cyan", linewidth=0.4)
    a = (eye.light_pipe_trocar_in_base - eye.centre_in_base) * 1e3
    b = (eye.light_pipe_tip_in_base - eye.centre_in_base) * 1e3
    ax.plot(*np.stack((a, b)).T, color="tab:orange", linewidth=3, label="light pipe")
    t = eye.instrument_trocar_in_eye * 1e3
    ax.scatter(*t, color="k", s=20, label="instrument trocar (RCM)")


def _path_figure(robot, s, name):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _eye_axes(ax, robot.eye)
    k = max(1, len(s.t) // 2000)
    ref, tip = s.reference_in_eye[::k] * 1e3, s.tip_in_eye[::k] * 1e3
    ax.plot(*ref.T, "--", color="tab:blue", label="reference")
    ax.plot(*tip.T, color="tab:red", linewidth=1, label="simulated tip")
    ax.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]", title=f"{name}: path in the eye")
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    ax2.plot(*ref.T, "--", color="tab:blue", label="reference")
    ax2.plot(*tip.T, color="tab:red", linewidth=1, label="simulated tip")
    ax2.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]", title="zoom on the path")
    span = np.ptp(ref, axis=0).max() / 2 + 0.1
    mid = (ref.max(axis=0) + ref.min(axis=0)) / 2
    ax2.set(xlim=(mid[0] - span, mid[0] + span), ylim=(mid[1] - span, mid[1] + span),
            zlim=(mid[2] - span, mid[2] + span))
    ax2.set_box_aspect((1, 1, 1))
    return _figure_png(fig)


def _time_figure(s, config, robot):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    t = s.t
    ax = axes[0]
    ax.plot(t, s.position_error * 1e6, label="tip position error [um]")
    ax.plot(t, s.direction_error * 1e3, label="direction error [mrad]")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-3)
    ax.legend(fontsize=8)
    ax.set_title("tracking")
    ax = axes[1]
    ax.plot(t, s.rcm_error * 1e6, color="tab:purple", label="RCM error [um]")
    ax.axhline(config.rcm_tolerance * 1e6, color="k", linestyle=":", label="tolerance")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(t, s.retina * 1e3, label="retina depth (tip/snake axis)")
    ax.plot(t, s.lens * 1e3, label="lens gap (exact)")
    ax.plot(t, s.light_pipe * 1e3, label="light pipe gap")
    ax.axhline(robot.eye.retina_margin * 1e3, color="tab:blue", linestyle=":")
    ax.axhline(config.lens_clearance * 1e3, color="tab:orange", linestyle=":")
    ax.set_yscale("log")
    ax.set_ylabel("clearance [mm]")
    ax.legend(fontsize=8)
    ax = axes[3]
    ax.plot(t, s.tip_force_estimate * 1e3, color="tab:green", alpha=0.5, linewidth=0.6,
            label="tip force, estimated from FBG")
    ax.plot(t, s.tip_force * 1e3, color="tab:green", label="tip force, true")
    ax.plot(t, s.sclera_force_estimate * 1e3, color="tab:brown", alpha=0.5, linewidth=0.6,
            label="sclera force, estimated")
    ax.plot(t, s.sclera_force * 1e3, color="tab:brown", label="sclera force, true")
    ax.set_ylabel("force [mN]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8, ncol=2)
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


def write_report(path, robots, runs, series_list, metrics_list, *, title: str,
                 notes: str = "") -> Path:
    """Write the HTML report of ``runs`` to ``path``; returns the path. ``robots``: one robot
    for all runs, or a sequence of one per run (each run's eye is drawn)."""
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
           f"<p>{notes}</p><h2>Summary</h2><p>Goals: {goals} (green: met).</p>"
           f"{summary_table(rows)}{''.join(sections)}</body></html>")
    path.write_text(doc, encoding="utf-8")
    return path
