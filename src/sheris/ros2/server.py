"""What ``sheris serve`` runs, assembled from its options: the robot node on the simulation,
on a remote CRTK robot (``--robot crtk:/NS``), or the bare simulation as a joint-level robot
(``--driver``); with teleoperation from ROS 2 devices (``--teleop``)."""

from __future__ import annotations


class Server:
    """A started/stopped pair of what runs (a node and its robot)."""

    def __init__(self, node, backend, what: str):
        self.node, self.backend, self.what = node, backend, what

    def start(self):
        self.node.start()

    def stop(self):
        self.node.stop()
        self.backend.close()

    @property
    def running(self) -> bool:
        return self.node.running

    def describe(self) -> str:
        return self.what

    def summary(self) -> str:
        s = self.node.loop_stats()
        return (f"{s['cycles']} cycles, period median {s['period_median'] * 1e3:.3f} ms, "
                f"p99 {s['period_p99'] * 1e3:.3f} ms, overruns {s['overrun_share']:.2%}")


def _controller_config(args):
    if not getattr(args, "config", None):
        return None, None
    import tomllib

    from ..control import ControllerConfig
    from ..teleop import TeleopConfig

    with open(args.config, "rb") as f:
        data = tomllib.load(f)
    control = ControllerConfig.from_dict(data["control"]) if "control" in data else None
    teleop = TeleopConfig.from_dict(data["teleop"]) if "teleop" in data else None
    return control, teleop


def build(robot, dds_node, args, namespace: str, rates: dict) -> Server:
    from .node import RobotNode
    from .robot import SimulatedRobot

    control_config, teleop_config = _controller_config(args)
    if getattr(args, "driver", False):
        from .remote import DriverNode

        backend = SimulatedRobot(robot, seed=args.seed, plant=_plant(args, robot))
        node = DriverNode(robot, backend, dds_node, namespace=namespace)
        return Server(node, backend, f"joint-level driver {namespace}")
    if getattr(args, "remote", None):
        from .remote import CrtkRobot, parse_remote

        backend = CrtkRobot(robot, dds_node, parse_remote(args.remote))
        what = f"robot node {namespace} on remote {args.remote}"
    else:
        backend = SimulatedRobot(robot, seed=args.seed, plant=_plant(args, robot))
        what = f"robot node {namespace} on the simulation"
    node = RobotNode(robot, backend, dds_node, namespace=namespace, rates=rates,
                     controller_config=control_config, gazebo=not args.no_gazebo,
                     force_rate=args.force_rate,
                     publisher=getattr(args, "publisher", "process"),
                     priority=getattr(args, "priority", 0))
    if getattr(args, "teleop", None):
        from .teleop import attach

        attach(node, args, teleop_config)
        what += f", teleop {args.teleop}"
    return Server(node, backend, what)


def _plant(args, robot):
    """``--plant`` (``sheris.sim.plant_params.resolve``): None for the ideal plant."""
    from ..sim.plant_params import resolve

    return resolve(getattr(args, "plant", "ideal"), robot.params)


__all__ = ["Server", "build"]
