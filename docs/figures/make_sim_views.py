"""Draw docs/figures/sim_views.png: the simulated microscope and side views of the scene.

The reference robot in the MuJoCo simulation at the scripted start (``sheris sim``'s first
frame: 8 mm of shaft through the 2 o'clock trocar, the snake straight, the light pipe at
10 o'clock), rendered offscreen by ``sheris.sim.render`` at 480 x 360 pixels per view.

Runs headless: ``sheris.sim`` picks ``MUJOCO_GL`` (EGL, else OSMesa) before MuJoCo is imported;
set ``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa`` yourself to choose.

Run: ``.venv/bin/python docs/figures/make_sim_views.py [-o PNG]`` (default: next to this script).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sheris import Robot
from sheris.sim import Simulation
from sheris.sim.render import SceneRenderer, save_png
from sheris.sim.scripted import start_configuration

WIDTH, HEIGHT = 480, 360   # pixels per camera view


def render(path: Path) -> Path:
    robot = Robot.reference()
    sim = Simulation(robot)
    sim.reset(start_configuration(robot))
    with SceneRenderer(sim, width=WIDTH, height=HEIGHT) as renderer:
        return save_png(path, renderer.views())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path,
                        default=Path(__file__).with_name("sim_views.png"))
    print(f"wrote {render(parser.parse_args().output)}")


if __name__ == "__main__":
    main()
