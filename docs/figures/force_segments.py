"""Figure for docs/force.md: the sensing segments, the forces and the bending moment they make.

Top: the instrument in the bend plane of its snake (frame S: z along the shaft toward the tip,
x the bend direction), the three FBG segments, the sclera at the trocar and the two forces.
Bottom: the lateral bending moment along the shaft that the forward model computes, the
quantity the gratings sense (segment I reads it at its nominal lever arm as a force).

    MPLBACKEND=Agg .venv/bin/python docs/figures/force_segments.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from sheris import Robot
from sheris.force import FbgSensor

MM, MN = 1e3, 1e3
OUT = Path(__file__).with_suffix(".png")


def main() -> None:
    robot = Robot.reference()
    sensor = FbgSensor.from_robot(robot)
    a = sensor.params.segment_positions
    dist = 0.012
    q = robot.from_eye([dist, 0.0, 0.0, 0.0, 0.6])  # yaw bend: the x-z plane of S
    frames = robot.link_frames(q)
    S = frames[robot.frame_names.index("snake_base")]
    to_s = np.linalg.inv(S)
    snake = np.array([(to_s @ f)[:3, 3] for f in frames[robot.frame_names.index("snake_base"):]])
    tip_frame = to_s @ frames[-1]
    tip = tip_frame[:3, 3]
    f_tip_s = np.array([-0.004, 0.0, -0.006])    # N in S: pushing back and across
    f_sclera_s = np.array([0.03, 0.0, 0.0])      # N in S, at the trocar point

    fig, (ax, am) = plt.subplots(2, 1, figsize=(9.0, 5.8), sharex=True,
                                 gridspec_kw={"height_ratios": [1.0, 1.0]})
    r = robot.params.tool.shaft_radius * MM
    z0 = -0.036 * MM
    ax.fill_between([z0, 0.0], -r, r, color="0.82", zorder=1)
    ax.plot(snake[:, 2] * MM, snake[:, 0] * MM, color="0.35", lw=5, solid_capstyle="round",
            zorder=2)
    for name, aj, colour in zip(("I", "II", "III"), a, ("tab:blue", "tab:green", "tab:purple")):
        ax.fill_between([-aj * MM - 0.5, -aj * MM + 0.5], -r, r, color=colour, zorder=3)
        ax.annotate(f"segment {name}\n{aj * MM:g} mm", (-aj * MM, r), (-aj * MM, 2.4),
                    ha="center", fontsize=9, color=colour,
                    arrowprops=dict(arrowstyle="-", color=colour, lw=0.8))
    # the eye wall through the trocar (a 12 mm sphere, cut by the bend plane)
    R_eye = robot.eye.radius * MM
    t = np.linspace(-0.35, 0.35, 100)
    ax.plot(-dist * MM + R_eye * (1 - np.cos(t)) - 0.0, R_eye * np.sin(t), color="tab:red",
            lw=1.5, zorder=0)
    ax.text(-dist * MM + 0.9, 3.3, "sclera (trocar)", color="tab:red", fontsize=9)
    ax.text(-dist * MM + 1.0, -3.0, "inside the eye →", color="tab:red", fontsize=9)
    tip_scale, sclera_scale = 350.0, 80.0  # mm of arrow per N
    ax.annotate("", (tip[2] * MM, tip[0] * MM),
                (tip[2] * MM - tip_scale * f_tip_s[2], tip[0] * MM - tip_scale * f_tip_s[0]),
                arrowprops=dict(arrowstyle="->", color="k", lw=1.6))
    ax.text(0.2, -3.3, r"$F_t$ = 7 mN on the tip ↗", fontsize=9)
    ax.annotate("", (-dist * MM, -r), (-dist * MM, -r - sclera_scale * f_sclera_s[0]),
                arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.6))
    ax.text(-dist * MM - 6.3, -2.4, r"$F_s$ = 30 mN", color="tab:red", fontsize=9)
    ax.plot([-dist * MM, 0.0], [-4.3, -4.3], color="0.3", lw=0.8)
    ax.text(-dist * MM / 2, -4.1, "dist = insertion depth", ha="center", fontsize=8)
    ax.text(0.3, -1.6, "S (snake base)", fontsize=8)
    ax.set_ylim(-4.8, 4.6)
    ax.set_xlim(-37.5, 6.5)
    ax.set_aspect("equal")
    ax.set_ylabel("x of S (bend direction), mm")
    ax.set_title("FBG segments and the forces they sense (snake bent 34° by yaw)", fontsize=10)

    # bending moment along the shaft: M(s) = sum (p_i - p(s)) x F_i, lateral part in S
    s = np.linspace(0.0, 0.036, 400)
    points = -s[:, None] * np.array([0.0, 0.0, 1.0])
    m = np.cross(tip - points, f_tip_s)
    m += np.where((s > dist)[:, None], np.cross(np.array([0.0, 0.0, -dist]) - points,
                                                f_sclera_s), 0.0)
    am.plot(-s * MM, m[:, 1] * MN * MM, color="k", label=r"$M_y$ (all forces)")
    m_tip = np.cross(tip - points, f_tip_s)
    am.plot(-s * MM, m_tip[:, 1] * MN * MM, color="0.5", ls="--", label=r"$M_y$ of the tip force")
    for aj, colour in zip(a, ("tab:blue", "tab:green", "tab:purple")):
        am.axvline(-aj * MM, color=colour, lw=1.0)
    am.axvline(-dist * MM, color="tab:red", lw=1.0, ls=":")
    am.axhline(0.0, color="0.7", lw=0.6)
    am.set_xlabel("position along the shaft from the snake base S, mm (tip to the right)")
    am.set_ylabel("bending moment, mN·mm")
    am.legend(fontsize=8, loc="upper right")
    am.set_title("Segment I sees the tip force only; II and III also the sclera force, whose "
                 "moment grows from the trocar", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT, dpi=130)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
