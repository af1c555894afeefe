"""``--plant ideal|realistic|FILE``: the simulated plant of ``sim``, ``evaluate``, ``teleop`` and
``serve`` (docs/plant.md)."""

from __future__ import annotations

PLANT_HELP = ("simulated plant: ideal (perfect, the default), realistic (the robot file's "
              "[plant] section: latency, actuator dynamics, friction, encoders, snake cables "
              "and tip-load yield, a bending shaft, eye motion; evaluate runs the ideal plant "
              "beside it) or a TOML file with a [plant] table")


def add_plant_option(parser) -> None:
    parser.add_argument("--plant", default="ideal", metavar="ideal|realistic|FILE",
                        help=PLANT_HELP)


def plant_from_args(args, robot):
    """The ``PlantParams`` of ``--plant`` (None: ideal); ``ParameterError`` naming the field."""
    from ..sim.plant_params import resolve

    return resolve(getattr(args, "plant", "ideal"), robot.params)


def plant_sim_options(args, robot, timestep: float):
    """``SimOptions`` at ``timestep`` with the ``--plant``, or None for the ideal plant (the
    command's own defaults then stand, unchanged)."""
    plant = plant_from_args(args, robot)
    if plant is None:
        return None
    from ..sim import SimOptions

    return SimOptions(timestep=timestep, plant=plant)
