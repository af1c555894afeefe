"""Draw docs/figures/frames.png: the frames of SHER + I²RIS in the eye, from the real kinematics.

A side view (orthographic projection onto the plane of the shaft and the snake's yaw bend,
chosen to contain the eye centre) of a configuration with the shaft through the trocar: left,
the whole shaft from S0 through the trocar into the eye, with the lens and the (projected)
light pipe; right, a zoom on the bent snake with its virtual joints. Frame axes: x red,
z blue; y is normal to the view plane for S0, S, the virtual joints and T, drawn as ⊙ (toward
the viewer) or ⊗ (away).

Run: ``.venv/bin/python docs/figures/make_frames_figure.py`` (writes next to this script).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Ellipse, Polygon, Rectangle  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from sheris import Robot  # noqa: E402

MM = 1e3
ROLL = 0.35          # rad: SHER roll of the drawn configuration
YAW = -0.70          # rad: snake yaw (pitch 0, so the snake bends in the view plane)
TIP_DEPTH = 0.0008   # m: the tip this far inside the retina
SHOWN_VIRTUAL = ("snake_yaw_01a", "snake_pitch_04b", "snake_yaw_07a", "snake_pitch_12b")


def configuration(robot: Robot) -> np.ndarray:
    """Shaft through the trocar, with the view plane (shaft, tool x) through the eye centre."""
    s, c = robot.eye.instrument_trocar_in_base, robot.eye.centre_in_base

    def tool_y_dot(tilt):  # the view plane's normal is the tool's y: make it normal to c - s
        q = robot.from_eye([0.0, ROLL, tilt, 0.0, YAW])
        return robot.link_frames(q)[robot.frame_names.index("tool")][:3, 1] @ (c - s)

    tilt = brentq(tool_y_dot, robot.lower[4], robot.upper[4])

    def depth(dist):
        tip = robot.forward(robot.from_eye([dist, ROLL, tilt, 0.0, YAW]))[:3, 3]
        return robot.eye.depth_inside(tip) - TIP_DEPTH

    dist = brentq(depth, 0.0, 2.0 * robot.eye.radius)
    return robot.from_eye([dist, ROLL, tilt, 0.0, YAW])


class View:
    """Orthographic projection onto the plane through the eye centre spanned by the shaft and
    the tool's x axis; 'up' is base +z projected, coordinates in mm from the eye centre."""

    def __init__(self, origin, normal):
        self.origin, self.normal = origin, normal / np.linalg.norm(normal)
        up = np.array([0.0, 0.0, 1.0])
        up = up - (up @ self.normal) * self.normal
        self.up = up / np.linalg.norm(up)
        self.right = np.cross(self.up, self.normal)  # normal points toward the viewer

    def __call__(self, p):
        d = np.asarray(p) - self.origin
        return MM * np.stack([d @ self.right, d @ self.up], axis=-1)

    def direction(self, v):
        return np.array([v @ self.right, v @ self.up])


def draw_frame(ax, view, T, name, length, label_xy, fontsize=9):
    """Frame axes at T's origin (x red, z blue, y green or ⊙/⊗), labelled at ``label_xy``
    (view mm) with a leader line."""
    o = view(T[:3, 3])
    arrows = [(0, "tab:red"), (2, "tab:blue")]
    y_out = T[:3, 1] @ view.normal
    if abs(y_out) < 0.9:
        arrows.append((1, "tab:green"))
    for axis, colour in arrows:
        d = view.direction(T[:3, axis]) * length
        ax.annotate("", xy=o + d, xytext=o, annotation_clip=False,
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.3, shrinkA=0,
                                    shrinkB=0))
    if abs(y_out) >= 0.9:  # y normal to the view: a dot toward the viewer, a cross away
        ax.plot(*o, marker="o" if y_out > 0 else "X", ms=5, mfc="white" if y_out > 0
                else "tab:green", mec="tab:green", mew=1.2, zorder=5)
    ax.annotate(name, o, xytext=label_xy, fontsize=fontsize, ha="center", va="center",
                arrowprops=dict(arrowstyle="-", color="0.5", lw=0.6, shrinkA=2, shrinkB=4),
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))


def draw_tube(ax, view, points, normals, radius, **style):
    """A tube of ``radius`` (m) through ``points`` (N, 3), its outline offset along the in-plane
    ``normals`` (N, 3): the frames' x axes, which lie in the view plane for a yaw bend."""
    P = view(points)
    n = np.array([view.direction(v) for v in normals])
    n *= radius * MM / np.linalg.norm(n, axis=1, keepdims=True)
    ax.add_patch(Polygon(np.vstack([P + n, (P - n)[::-1]]), closed=True, **style))


def lens_outline(view, robot):
    """Outline of the lens ellipsoid in the view: the projection of an axis-aligned ellipsoid
    onto a plane is the ellipse with covariance-like matrix P A P^T, A = diag(semi-axes²)."""
    A = np.diag(np.asarray(robot.eye.lens_semi_axes) ** 2)
    P = np.stack([view.right, view.up])
    M = P @ A @ P.T * MM ** 2
    w, V = np.linalg.eigh(M)
    angle = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
    return view(robot.eye.lens_centre_in_base), 2 * np.sqrt(w[1]), 2 * np.sqrt(w[0]), angle


def main() -> Path:
    robot = Robot.reference()
    q = configuration(robot)
    frames = robot.link_frames(q)
    F = dict(zip(robot.frame_names, frames))
    eye, tool, snake = robot.eye, robot.params.tool, robot.params.snake
    view = View(eye.centre_in_base, F["tool"][:3, 1])
    names = ["snake_base"] + list(robot.frame_names[7:])
    snake_points = np.array([F[n][:3, 3] for n in names])
    snake_normals = np.array([F[n][:3, 0] for n in names])
    shaft_points = np.array([F["tool"][:3, 3], F["snake_base"][:3, 3]])
    shaft_normals = np.array([F["tool"][:3, 0]] * 2)

    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(12, 8.2),
                                   gridspec_kw=dict(width_ratios=[1.0, 1.1]))
    # ---- overview ----
    R = eye.radius * MM
    ax.add_patch(Circle((0, 0), R, fc="#f3efe6", ec="0.35", lw=1.2))
    ax.add_patch(Circle((0, 0), R - eye.retina_margin * MM, fc="none", ec="0.6", lw=0.6,
                        ls=":"))
    centre, width, height, angle = lens_outline(view, robot)
    ax.add_patch(Ellipse(centre, width, height, angle=angle, fc="#cfe3f3", ec="tab:blue",
                         lw=0.8, alpha=0.8))
    ax.annotate("lens", centre + (0, 0.8), fontsize=9, ha="center", va="center",
                color="tab:blue")
    pipe = view(np.array([eye.light_pipe_trocar_in_base - 0.012 * eye.light_pipe_direction,
                          eye.light_pipe_tip_in_base]))
    ax.plot(*pipe.T, color="goldenrod", lw=2.5, alpha=0.8, solid_capstyle="round")
    ax.annotate("light pipe\n(projected)", pipe[0] + (0, 2.5), fontsize=8, ha="center",
                color="darkgoldenrod")
    draw_tube(ax, view, shaft_points, shaft_normals, tool.shaft_radius * 2.5, fc="0.55", lw=0)
    draw_tube(ax, view, snake_points, snake_normals, snake.radius * 2.5, fc="darkorange", lw=0)
    trocar = view(eye.instrument_trocar_in_base)
    ax.plot(*trocar, marker="o", ms=9, mfc="none", mec="crimson", mew=2)
    ax.annotate("trocar (RCM)", trocar + (2.0, 0.5), fontsize=9, color="crimson")
    s0 = view(F["tool"][:3, 3])
    draw_frame(ax, view, F["tool"], "S0 (tool)", 8, s0 + (-9, -4))
    E = np.eye(4)
    E[:3, 3] = eye.centre_in_base
    draw_frame(ax, view, E, "E (eye centre,\naxes of B)", 5, (-6.5, -4.0), fontsize=8.5)
    ax.annotate("shaft", view(shaft_points.mean(axis=0)) + (2.5, -1), fontsize=9)
    ax.set_title("Side view: the shaft through the trocar into the eye", fontsize=11)
    ax.set_aspect("equal")
    ax.set_xlabel("mm in the view plane, from the eye centre")
    ax.set_ylabel("mm (base +z projected)")
    ax.set_xlim(-R - 4, max(R, s0[0] + 9) + 2)
    ax.set_ylim(-R - 2, s0[1] + 4)
    ax.grid(alpha=0.2)

    # ---- zoom on the snake ----
    base = F["snake_base"]
    draw_tube(zoom, view, np.array([base[:3, 3] - 0.0015 * base[:3, 2], base[:3, 3]]),
              shaft_normals, tool.shaft_radius, fc="0.75", ec="0.5", lw=0.6)
    draw_tube(zoom, view, snake_points, snake_normals, snake.radius, fc="#f6c48a", ec="#c88a3c",
              lw=0.6)
    P = view(snake_points)
    zoom.plot(*P[1:-1].T, ".", color="0.25", ms=3.5, zorder=4)
    tip = P[-1]
    # the retina near the tip
    a = np.arctan2(tip[1], tip[0])
    arc = np.linspace(a - 0.45, a + 0.45, 100)
    zoom.plot(R * np.cos(arc), R * np.sin(arc), color="0.35", lw=1.4)
    zoom.annotate("retina", R * np.array([np.cos(a - 0.1), np.sin(a - 0.1)]), fontsize=9,
                  color="0.3", xytext=(8, -10), textcoords="offset points")
    lo = np.minimum(P.min(axis=0), tip + 1.1 * (tip / np.linalg.norm(tip))) - 0.9
    hi = P.max(axis=0) + 0.9
    span = max(hi - lo)
    mid = 0.5 * (lo + hi)
    zoom.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    zoom.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.add_patch(Rectangle(mid - span / 2, span, span, fc="none", ec="0.2", ls="--", lw=0.8))
    # labels on the concave side of the bend, with leader lines
    shown = [("snake_base", "S (snake base),\nwhere snake_yaw_01a turns")] + \
        [(n, n) for n in SHOWN_VIRTUAL[1:]] + [("tip", "T (tip)")]
    for name, label in shown:
        T = F[name]
        o = view(T[:3, 3])
        away = -view.direction(T[:3, 0])  # the frame's -x: the inside of a negative yaw bend
        away /= np.linalg.norm(away)
        draw_frame(zoom, view, T, label, 0.45, o + 1.3 * away, fontsize=8.5)
    zoom.set_aspect("equal")
    zoom.grid(alpha=0.2)
    n = snake.joint_count
    zoom.set_title(f"The I²RIS: {n} rolling joints = {2 * n} virtual joints (dots), "
                   f"snake yaw {np.degrees(q[5]):.0f}°", fontsize=11)
    zoom.set_xlabel("mm in the view plane, from the eye centre")
    zoom.set_ylabel("mm (base +z projected)")
    fig.text(0.5, 0.012, "Frame axes: x red, z blue, y green (⊙ toward the viewer, ⊗ away). "
             "Orthographic view onto the plane of the shaft and the tool's x axis, through the "
             "eye centre; left, shaft and snake drawn 2.5× wider.\n"
             f"q = {np.array2string(q, precision=4, separator=', ')} (m, rad). The base frame B "
             f"(not drawn) has its origin {-MM * eye.centre_in_base[2]:.0f} mm above the eye "
             "centre; at q = 0, S0 sits at B's origin.",
             ha="center", fontsize=8.5, color="0.25")
    fig.tight_layout(rect=(0, 0.05, 1, 0.98))
    out = Path(__file__).with_name("frames.png")
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main())
