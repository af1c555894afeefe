"""``SimOptions``: every setting of a simulation, validated on construction. Units SI."""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..model.fields import ParameterError, check_number
from .plant_params import PlantParams

SNAKE_MODELS = ("kinematic", "coupled")


def _period_steps(field: str, rate: float, timestep: float) -> int:
    """Steps per period of ``rate`` (Hz); the period must be a whole number of steps."""
    steps = 1.0 / (rate * timestep)
    n = round(steps)
    if n < 1 or abs(steps - n) > 1e-6 * steps:
        raise ParameterError(field, f"1/rate must be a whole number of timesteps ({timestep!r} s)",
                             rate)
    return n


@dataclass(frozen=True)
class SimOptions:
    """Settings of a :class:`~sheris.sim.Simulation`.

    Attributes:
        timestep: physics step (s).
        seed: seed of the sensor noise; a seed gives the same run every time.
        sclera_stiffness: spring between the instrument trocar and the shaft line (N/m).
        sclera_damping: damper on the shaft's lateral velocity at the trocar (N s/m).
        retina_stiffness: spring on the tip's penetration beyond the retina sphere (N/m).
        retina_damping: damper on the penetration rate while in contact (N s/m).
        trocar_radius: radius of the trocar's port (m): the sclera holds the shaft, and the
            tool is in the eye, only through this disc about the trocar point (beyond it the
            shaft is out of the port and the tissue lets go).
        eye_rotation: let the eyeball turn in its orbit (ball joint at its centre) on a
            rotational spring, so the trocars move with it.
        eye_stiffness: the orbit's rotational spring (N m/rad); eye_damping its damper
            (N m s/rad).
        sensor_rate: sampling rate of the sensors and of the recording (Hz); its period must be
            a whole number of timesteps.
        control_rate: rate at which :meth:`Simulation.run` calls the controller (Hz); None: the
            sensor rate.
        fbg_noise: add the FBG sensor model's noise to the wavelengths.
        temperature_change: temperature change seen by the FBGs (K), common to all gratings.
        realtime: pace :meth:`Simulation.run` to the wall clock (teleoperation); otherwise as
            fast as possible.
        actuator_lag: time constant of the joints' velocity loops (s): the joint speed follows
            a command step as ``1 - exp(-t / lag)``.
        snake_model: ``"kinematic"`` (the virtual joints placed exactly from the kinematics
            core, the fast default) or ``"coupled"`` (24 simulated hinges tied by equality
            constraints, the baseline).
        plant: the realistic plant between the commands, the robot and the sensors
            (:class:`~sheris.sim.plant_params.PlantParams`: latency, actuator dynamics,
            friction, encoders, the snake's cables); None: the ideal plant.
    """

    timestep: float = 1e-3
    seed: int = 0
    sclera_stiffness: float = 150.0
    sclera_damping: float = 0.5
    retina_stiffness: float = 20.0
    retina_damping: float = 0.0
    trocar_radius: float = 0.002
    eye_rotation: bool = False
    eye_stiffness: float = 0.02
    eye_damping: float = 2e-4
    sensor_rate: float = 1000.0
    control_rate: float | None = None
    fbg_noise: bool = True
    temperature_change: float = 0.0
    realtime: bool = False
    actuator_lag: float = 0.005
    snake_model: str = "kinematic"
    plant: PlantParams | None = None

    def __post_init__(self):
        f = "SimOptions."
        check_number(f + "timestep", self.timestep, positive=True)
        if self.timestep > 0.01:
            raise ParameterError(f + "timestep", "must be <= 0.01 s (the tissue springs need "
                                 "small steps)", self.timestep)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f + "seed", "expected a non-negative integer", self.seed)
        for name in ("sclera_stiffness", "sclera_damping", "retina_stiffness", "retina_damping",
                     "eye_damping"):
            check_number(f + name, getattr(self, name), nonnegative=True)
        for name in ("eye_stiffness", "sensor_rate", "actuator_lag", "trocar_radius"):
            check_number(f + name, getattr(self, name), positive=True)
        check_number(f + "temperature_change", self.temperature_change)
        for name in ("eye_rotation", "fbg_noise", "realtime"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f + name, "expected True or False", getattr(self, name))
        if self.snake_model not in SNAKE_MODELS:
            raise ParameterError(f + "snake_model", f"must be one of {list(SNAKE_MODELS)}",
                                 self.snake_model)
        if self.plant is not None and not isinstance(self.plant, PlantParams):
            raise ParameterError(f + "plant", "expected PlantParams or None", self.plant)
        self.sensor_steps  # noqa: B018 (validates the rates against the timestep)
        if self.control_rate is not None:
            check_number(f + "control_rate", self.control_rate, positive=True)
            self.control_steps  # noqa: B018

    @property
    def sensor_steps(self) -> int:
        """Physics steps per sensor sample."""
        return _period_steps("SimOptions.sensor_rate", self.sensor_rate, self.timestep)

    @property
    def control_steps(self) -> int:
        """Physics steps per controller call."""
        if self.control_rate is None:
            return self.sensor_steps
        return _period_steps("SimOptions.control_rate", self.control_rate, self.timestep)

    def to_dict(self) -> dict:
        """The options as a plain dict (for recordings); the plant only when not ideal (an
        ideal run's recording is the same as before the plant existed)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        plant = out.pop("plant")
        if plant is not None:
            out["plant"] = plant.to_dict()
        return out
