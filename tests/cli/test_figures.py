"""The script that draws docs/figures/sim_views.png runs headless and draws the two views."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio

SCRIPT = Path(__file__).parents[2] / "docs" / "figures" / "make_sim_views.py"


def test_the_sim_views_script_renders_headless(tmp_path):
    out = tmp_path / "views.png"
    run = subprocess.run([sys.executable, str(SCRIPT), "-o", str(out)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    image = imageio.imread(out)
    assert image.shape[:2] == (360, 960)
    left, right = image[:, :480, :3], image[:, 480:, :3]
    for view in (left, right):  # each view shows the eye (reddish), not a blank frame
        red = (view[..., 0].astype(int) - view[..., 2]) > 60
        assert 0.05 < red.mean() < 0.9
