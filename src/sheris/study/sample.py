"""One sample of a study: its seeds, its drawn values, and the robot, plant, simulation options
and controller configuration they make.

Seeds: sample ``k`` owns ``SeedSequence(seed).spawn(samples)[k]`` (built directly as
``SeedSequence(seed, spawn_key=(k,))``, the same sequence, without spawning the others); its
children ``(k, 0)`` draw the varied values and ``(k, 1 + j, 0)`` and ``(k, 1 + j, 1)`` seed
the simulation's noise and the run's own draws (an adversarial stream) of the sample's j-th
run label. A run's numbers thus depend on the study's seed, the sample index and the label
only: not on the engine, the worker count or the order the runs are done in.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..model import params as model_params
from ..model.fields import ParameterError
from . import paths
from .tomltext import dumps


def sample_seed(seed: int, k: int) -> np.random.SeedSequence:
    """Sample ``k``'s seed: ``SeedSequence(seed).spawn(k + 1)[k]``."""
    return np.random.SeedSequence(seed, spawn_key=(k,))


def run_seeds(seed: int, k: int, j: int) -> tuple[int, np.random.SeedSequence]:
    """The simulation's noise seed and the run's own seed sequence, run label ``j`` of
    sample ``k``."""
    noise = int(np.random.SeedSequence(seed, spawn_key=(k, 1 + j, 0)).generate_state(1)[0])
    return noise, np.random.SeedSequence(seed, spawn_key=(k, 1 + j, 1))


def draw(study, k: int) -> dict:
    """The varied values of sample ``k``: ``{field: value}`` in the study's order."""
    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(k, 0)))
    nominal = nominal_tables(study)
    return {v.field: v.distribution.draw(rng, paths.get(nominal[v.domain], v.keys))
            for v in study.vary}


#: The nominal tables of the studies this process has seen, by digest (parsed once).
_NOMINAL: dict = {}


def nominal_tables(study) -> dict:
    """The tables the study varies, as the files and the fixed tables give them (shared:
    read them, replace them with :func:`paths.put` copies, do not edit them in place)."""
    import tomllib

    from ..control import ControllerConfig

    key = study.digest
    if key not in _NOMINAL:
        control = ControllerConfig.from_dict(study.control, "control")
        _NOMINAL[key] = {"robot": tomllib.loads(study.robot_text), "plant": study.plant_table,
                         "sim": dict(study.sim), "control": dataclasses.asdict(control)}
    return dict(_NOMINAL[key])


@dataclass(frozen=True)
class Sample:
    """Sample ``index``: its drawn ``values``, the simulated robot's parameters and their TOML
    text, the plant (None: ideal), the simulation options' fields (no seed yet) and the
    controller configuration."""

    index: int
    values: dict
    robot_params: object
    robot_text: str
    plant: object
    sim: dict
    config: object


#: How each domain's own validation names its fields (the prefix before the path).
_PREFIXES = {"robot": "", "plant": "plant.", "sim": "SimOptions.", "control": "control."}


def _culprits(study, domain: str, exc: ValueError) -> list:
    """The varied fields of ``domain`` that ``exc`` names (all of them if it names none)."""
    mine = [v for v in study.vary if v.domain == domain]
    named = getattr(exc, "field", None)
    prefix = _PREFIXES[domain]
    if isinstance(named, str) and named.startswith(prefix):
        named = named[len(prefix):]
        hits = [v for v in mine if named.startswith(paths.text(v.keys))
                or paths.text(v.keys).startswith(named)]
        if hits:
            return hits
    return mine


def build(study, k: int) -> Sample:
    """Sample ``k`` (``ValueError`` naming the varied field, the sample and the value when
    the drawn value is one the field cannot take)."""
    from ..control import ControllerConfig
    from ..force.params import from_robot_params as force_params
    from ..sim import SimOptions
    from ..sim.plant_params import from_section

    values = draw(study, k)
    tables = nominal_tables(study)
    for v in study.vary:
        tables[v.domain] = paths.put(tables[v.domain], v.keys, values[v.field])

    def check(domain, make):
        try:
            return make()
        except ValueError as exc:
            changed = _culprits(study, domain, exc)
            if not changed:
                raise
            drawn = ", ".join(f"{v.field} = {values[v.field]!r}" for v in changed)
            raise ParameterError(f"{changed[0].where}.field", f"sample {k} draws {drawn}, "
                                 f"which the {domain} refuses: {exc}", has_value=False) from None

    robot_text = dumps(tables["robot"]) if any(v.domain == "robot" for v in study.vary) \
        else study.robot_text
    params = check("robot", lambda: model_params.loads(robot_text, source="<study sample>"))
    check("robot", lambda: force_params(params))
    plant = None if tables["plant"] is None else check("plant",
                                                         lambda: from_section(tables["plant"]))
    config = check("control", lambda: ControllerConfig.from_dict(tables["control"], "control"))
    if plant is not None:
        check("plant", lambda: _plant_timing(plant, config.timestep))
    check("sim", lambda: SimOptions(timestep=config.timestep, plant=plant, **tables["sim"]))
    return Sample(k, values, params, robot_text, plant, tables["sim"], config)


def _plant_timing(plant, timestep: float) -> None:
    """The plant's times checked against the step as the simulation will (whole steps)."""
    from ..sim.plant import whole_steps

    whole_steps("plant.latency", plant.latency, timestep)
    whole_steps("plant.measurement_delay", plant.measurement_delay, timestep)
    if plant.hold_rate is not None:
        if plant.hold_rate * timestep > 1.0 + 1e-9:
            raise ParameterError("plant.hold_rate", f"must be <= 1/timestep ({1 / timestep!r} "
                                 "Hz)", plant.hold_rate)
        whole_steps("plant.hold_rate (its period)", 1.0 / plant.hold_rate, timestep)


def check_samples(study, progress=None) -> None:
    """Build every sample once (cheap: numbers and parameter files, no simulation), so a
    drawn value a field cannot take fails now, naming it; ``progress(done)`` after each."""
    for k in range(study.samples):
        build(study, k)
        if progress is not None:
            progress(k + 1)


def robot_info(sample: Sample):
    """The run file's :class:`~sheris.evaluation.runfile.RobotInfo` of a sample's simulated
    robot, the parameter text it was built from embedded."""
    from ..evaluation.runfile import RobotInfo, fingerprint

    return RobotInfo(sample.robot_params.name, fingerprint(sample.robot_params),
                     sample.robot_text)
