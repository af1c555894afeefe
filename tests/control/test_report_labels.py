"""The report names what it draws: the trajectories' descriptions state the tip's own radius
(the "2 mm circle" is 2 mm along the retina), and every time panel has units and labels."""

import re

import numpy as np

from sheris import Robot
from sheris.trajectories.standard import _circle_path, _spiral_path


def test_circle_and_spiral_name_the_tip_radius():
    eye = Robot.reference().eye
    for build in (_circle_path, _spiral_path):
        path, description = build(eye)
        p = np.vstack([s.positions for s in path.segments])
        centre = p[0] if build is _spiral_path else np.array([0.0, 0.0, p[0, 2]])
        # oracle: the largest distance of the tip from the path's axis (z, or the start)
        axis = np.array([0.0, 0.0, 1.0]) if build is _circle_path else \
            p[0] / np.linalg.norm(p[0])
        rel = p - centre
        radius = np.max(np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1))
        stated = float(re.search(r"([\d.]+) mm for the tip", description).group(1))
        assert abs(stated - radius * 1e3) < 0.01, (description, radius)
        assert "2 mm along the retina" in description


def test_time_panels_are_labelled(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sheris.control import ControllerConfig
    from sheris.evaluation import report
    from sheris.evaluation.metrics import Series

    robot = Robot.reference()
    n = 50
    t = np.linspace(0.0, 1.0, n)
    z = np.full(n, 1e-6)
    s = Series(t, z, z, z, z + 1e-3, z + 2e-3, z + 3e-3, z, z, z, z, np.zeros((n, 3)),
               np.zeros((n, 3)))
    captured = []
    real = report._figure_png
    report._figure_png = lambda fig: captured.append(fig) or real(fig)
    try:
        report._time_figure(s, ControllerConfig(), robot)
    finally:
        report._figure_png = real
    for ax in captured[0].axes:
        assert re.search(r"\[(µm|mrad|mm|mN)\]", ax.get_ylabel()), ax.get_ylabel()
        labels = [line.get_label() for line in ax.get_lines()]
        assert all(not label.startswith("_") for label in labels), labels  # every line named
        assert ax.get_legend() is not None
    rcm = [l.get_label() for l in captured[0].axes[2].get_lines()]
    assert any("tolerance" in l and "20 µm" in l for l in rcm)
    assert any("goal" in l and "50 µm" in l for l in rcm)
    plt.close("all")
