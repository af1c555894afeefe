"""The study file (TOML): what runs, what varies and how, how many samples, the seed.

A study is validated whole when it is read (:func:`load`), before anything runs: an unknown
key, a bad distribution, a path to no field or a value a field cannot take is one
``ParameterError`` naming the field (``vary[2].std``, ``cases[0].names[1]``) and the value.
Every sample's drawn parameters are checked too (:func:`sheris.study.sample.check_samples`).

Top level: ``format = "sheris.study/1"``, ``name``, ``samples`` (draws of the varied values;
every draw runs every case), ``seed``, ``plant`` (``"ideal"``, ``"realistic"``: the robot
file's ``[plant]``, or a plant file), ``controller_model`` (``"nominal"``: the controller, the
planner and the force estimator know the robot file as it is while the simulated robot is the
drawn one: a calibration error; ``"perturbed"``: they know the drawn robot), ``robot`` (a
parameter file; default: the command's ``--robot``, else the shipped one), ``duration`` (a cap
on each run's simulated time, s), ``keep_runs`` (``"all"``, the default; ``"failures"``:
only the runs that fail a goal keep their run file; ``"worst"``: none while the study runs,
the worst runs' at the end, run again: a run is a function of the study, its sample and its
label, :mod:`sheris.study.sample`). Tables: ``[sim]`` and ``[control]`` fix
simulation options and controller settings for every run; ``[[cases]]`` (:mod:`sheris.study.modes`);
``[[vary]]``: ``field`` and a distribution (:mod:`sheris.study.distributions`).

A ``field`` is a domain and a path in it (:mod:`sheris.study.paths`):

- ``robot.<path>``: any field of the robot parameter file (joint origins, the tool, the snake,
  the eye, ``force_sensor``: FBG calibration, noise, ...), changed on the simulated robot;
- ``plant.<path>``: the realistic plant's ``[plant]`` table (latency, actuators, friction,
  encoders, noise, the snake's cables);
- ``sim.<name>``: a :class:`~sheris.sim.SimOptions` field (contact stiffness, eye rotation,
  FBG noise, temperature, ...);
- ``control.<name>``: a :class:`~sheris.control.ControllerConfig` field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..model import params as model_params
from ..model.fields import ParameterError, Table
from . import paths
from .distributions import Distribution, from_table as distribution_from_table
from .modes import MODES, Case

FORMAT = "sheris.study/1"
DOMAINS = ("robot", "plant", "sim", "control")
CONTROLLER_MODELS = ("nominal", "perturbed")
#: Which runs keep their run file: every one, those that fail a goal, or only the worst runs,
#: run again at the end (a standard trajectory's file is some 7 MB: a 1000-run study's are
#: 7 GB; the records, some 2 kB each, are always kept).
KEEP_RUNS = ("all", "failures", "worst")
#: SimOptions fields a study does not set: its own (the step follows the controller, the seed
#: is drawn per run, the plant is ``plant``) and the wall-clock pacing.
SIM_FIXED = ("timestep", "seed", "realtime", "plant")
#: The controller's cycle budget in a study unless ``[control]`` sets it: the largest, so that
#: a run's result is the controller's and not the host's load (no ``deadline`` cycles), the
#: same on any engine and worker count.
STUDY_CYCLE_BUDGET = 1.0
#: Most runs a study may ask for (samples x runs per sample).
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class Vary:
    """One varied field: its ``domain`` (:data:`DOMAINS`), its path ``keys`` in the domain's
    table, the distribution, and its place in the file (``vary[i]``)."""

    field: str
    domain: str
    keys: tuple
    distribution: Distribution
    where: str


@dataclass(frozen=True)
class Study:
    """A validated study (see the module doc). ``robot_text``: the robot parameter file's text;
    ``plant_table``: the nominal ``[plant]`` table (None: the ideal plant); ``sim`` and
    ``control``: the fixed tables; ``text``: the study file's own text."""

    name: str
    samples: int
    seed: int
    plant: str
    controller_model: str
    duration: float | None
    keep_runs: str
    cases: tuple[Case, ...]
    vary: tuple[Vary, ...]
    robot_text: str
    robot_source: str
    plant_table: dict | None
    sim: dict
    control: dict
    text: str
    source: str

    @property
    def labels(self) -> tuple[str, ...]:
        """The runs of one sample, one label per case run (``circle``, ``teleop-still``)."""
        return tuple(label for case in self.cases for label in case.labels)

    @property
    def runs(self) -> int:
        return self.samples * len(self.labels)

    def case(self, label: str) -> Case:
        for case in self.cases:
            if label in case.labels:
                return case
        raise KeyError(label)

    @property
    def digest(self) -> str:
        """Identifies what the study computes: its file's text and the robot's."""
        h = hashlib.sha256(self.text.encode("utf-8"))
        h.update(b"\0" + self.robot_text.encode("utf-8"))
        for case in self.cases:
            h.update(b"\0" + case.digest().encode("utf-8"))
        return h.hexdigest()[:16]


def load(path: str | Path, robot: str | Path | None = None) -> Study:
    """Read and validate a study file; ``robot``: the parameter file when the study names
    none (default: the shipped one)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("study file", f"cannot read: {exc.strerror}", str(path)) from None
    return loads(text, source=str(path), robot=robot)


def loads(text: str, source: str = "<string>", robot: str | Path | None = None) -> Study:
    """Validate the TOML text of a study (files it names are relative to ``source``'s
    directory)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("study file", f"not valid TOML: {exc}", source) from None
    base = Path(source).parent if source and not source.startswith("<") else Path.cwd()
    top = Table(data, "")
    fmt = top.raw("format", None)
    if fmt != FORMAT:
        raise ParameterError("format", f"expected {FORMAT!r}", fmt)
    name = top.string("name")
    samples = top.integer("samples", minimum=1)
    seed = top.integer("seed", minimum=0)
    duration = top.number("duration", positive=True) if top.has("duration") else None
    controller_model = top.string("controller_model", "nominal", choices=CONTROLLER_MODELS)
    keep_runs = top.string("keep_runs", "all", choices=KEEP_RUNS)
    robot_file = top.string("robot") if top.has("robot") else None
    if robot_file and robot:
        raise ParameterError("robot", f"the study names its robot file; leave out --robot "
                             f"({str(robot)!r})", robot_file)
    robot_path = (base / robot_file) if robot_file else (Path(robot) if robot else
                                                         model_params.reference_path())
    try:
        robot_text = robot_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("robot", f"cannot read: {exc.strerror}", str(robot_path)) from None
    robot_params = model_params.loads(robot_text, source=str(robot_path))
    plant_choice = top.string("plant", "ideal")
    plant_table = _plant_table(plant_choice, robot_params, base)
    sim = _fixed_sim(top.raw("sim", {}))
    control = _fixed_control(top.raw("control", {}))
    cases = tuple(_case(t, base) for t in top.array_of_tables("cases"))
    vary_tables = top.raw("vary", [])
    if not isinstance(vary_tables, list):
        raise ParameterError("vary", "expected an array of tables ([[vary]])", vary_tables)
    top.finish()
    for i, case in enumerate(cases):
        need = getattr(case, "min_duration", 0.0)
        if duration is not None and duration < need:
            raise ParameterError("duration", f"cases[{i}] ({case.mode}) needs runs of at least "
                                 f"{need:g} s", duration)
    labels = [label for case in cases for label in case.labels]
    for i, label in enumerate(labels):
        if labels.index(label) != i:
            raise ParameterError("cases", "two cases run the same label; give one a 'label'",
                                 label)
    if samples * len(labels) > MAX_RUNS:
        raise ParameterError("samples", f"{samples} x {len(labels)} runs per sample is more "
                             f"than {MAX_RUNS}", samples)
    nominal = {"robot": tomllib.loads(robot_text), "plant": plant_table, "sim": sim,
               "control": dataclasses.asdict(_controller(control))}
    vary = tuple(_vary(Table(v, f"vary[{i}]"), nominal, plant_choice)
                 for i, v in enumerate(vary_tables))
    for i, v in enumerate(vary):
        for w in vary[:i]:
            if v.domain == w.domain and (v.keys[:len(w.keys)] == w.keys
                                         or w.keys[:len(v.keys)] == v.keys):
                raise ParameterError(f"{v.where}.field", f"overlaps {w.where}.field "
                                     f"({w.field!r})", v.field)
    return Study(name, samples, seed, plant_choice, controller_model, duration, keep_runs,
                 cases, vary,
                 robot_text, str(robot_path), plant_table, sim, control, text, source)


def _controller(control: dict):
    from ..control import ControllerConfig

    return ControllerConfig.from_dict(control, "control")


def _plant_table(choice: str, robot_params, base: Path) -> dict | None:
    from ..sim import plant_params

    if choice == "ideal":
        return None
    if choice == "realistic":
        if plant_params.SECTION not in robot_params.sections:
            raise ParameterError("plant", f"the robot file {robot_params.source!r} has no "
                                 "[plant] section for the realistic preset", choice)
        table = dict(robot_params.sections[plant_params.SECTION])
    else:
        path = base / choice
        plant_params.load(path)  # validated (errors name the file)
        table = tomllib.loads(path.read_text(encoding="utf-8"))[plant_params.SECTION]
    plant_params.from_section(table)
    return table


def _fixed_sim(data) -> dict:
    from ..sim import SimOptions

    t = Table(data, "sim")
    known = [f.name for f in dataclasses.fields(SimOptions) if f.name not in SIM_FIXED]
    values = {k: t.raw(k) for k in known if t.has(k)}
    for k in SIM_FIXED:
        if k in data:
            raise ParameterError(f"sim.{k}", "set by the study itself (timestep: [control]; "
                                 "seed: drawn per run; plant: the top-level 'plant')", data[k])
    t.finish()
    try:
        options = SimOptions(**values)
    except ParameterError as exc:  # named as the study names it: sim.<name>
        raise ValueError(str(exc).replace("SimOptions.", "sim.", 1)) from None
    return {k: getattr(options, k) for k in known}


def _fixed_control(data) -> dict:
    if not isinstance(data, dict):
        raise ParameterError("control", "expected a table", data)
    control = dict(data)
    control.setdefault("cycle_budget", STUDY_CYCLE_BUDGET)
    _controller(control)
    return control


def _case(t: Table, base: Path) -> Case:
    mode = t.string("mode", choices=tuple(MODES))
    return MODES[mode].from_table(t, base)


def _vary(t: Table, nominal: dict, plant_choice: str) -> Vary:
    field = t.string("field")
    domain, _, rest = field.partition(".")
    if domain not in DOMAINS or not rest:
        raise ParameterError(f"{t.path}.field", f"expected <domain>.<path> with a domain of "
                             f"{list(DOMAINS)}", field)
    try:
        keys = paths.parse(rest)
    except ValueError as exc:
        raise ParameterError(f"{t.path}.field", str(exc), field) from None
    if domain == "robot" and keys[0] == "plant":
        raise ParameterError(f"{t.path}.field", "the plant is varied as plant.<path> "
                             f"(plant.{paths.text(keys[1:])})", field)
    if domain == "robot" and keys[0] in ("format", "name"):
        raise ParameterError(f"{t.path}.field", "not a number of the robot", field)
    table = nominal[domain]
    if table is None:
        raise ParameterError(f"{t.path}.field", f"the study's plant is {plant_choice!r}: no "
                             "[plant] to vary (set plant = 'realistic' or a plant file)", field)
    try:
        value = paths.get(table, keys)
    except KeyError as exc:
        raise ParameterError(f"{t.path}.field", f"no field {exc.args[0]!r} in the {domain} "
                             "table", field) from None
    dist = distribution_from_table(t)
    t.finish()
    if dist.kind != "choice" and not _numeric(value):
        raise ParameterError(f"{t.path}.distribution", f"{dist.kind} draws numbers; {field} "
                             f"holds {value!r} (use choice)", dist.kind)
    if dist.kind == "choice" and isinstance(value, dict):
        raise ParameterError(f"{t.path}.field", "a table: vary its fields one by one", field)
    return Vary(field, domain, keys, dist, t.path)


def _numeric(value) -> bool:
    if isinstance(value, list):
        return bool(value) and all(map(_numeric, value))
    return isinstance(value, (int, float)) and not isinstance(value, bool)
