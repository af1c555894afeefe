"""ControllerConfig: defaults, validation with the field named, TOML reading."""

import pytest

from sheris import ParameterError
from sheris.control import ControllerConfig


def test_defaults_are_valid_and_frozen():
    c = ControllerConfig()
    assert c.rcm_tolerance == 20e-6 and c.task == "pose"
    with pytest.raises(AttributeError):
        c.rcm_tolerance = 1.0  # frozen


@pytest.mark.parametrize("field,value,match", [
    ("rcm_tolerance", -1e-6, "rcm_tolerance: must be > 0"),
    ("position_gain", float("nan"), "position_gain: must be finite"),
    ("retina_eta", 1000.0, "retina_eta: times timestep"),
    ("speed_fraction", 1.5, "speed_fraction: must lie in"),
    ("joint_margin", 0.3, "joint_margin: must be < 0.25"),
    ("task", "orientation", "task: must be one of"),
    ("solver_max_iterations", 0, "solver_max_iterations: expected an integer"),
    ("damping", "1e-6", "damping: expected a number"),
])
def test_bad_values_name_the_field(field, value, match):
    with pytest.raises(ParameterError, match=match):
        ControllerConfig(**{field: value})


def test_replace_validates_again():
    assert ControllerConfig().replace(task="position").task == "position"
    with pytest.raises(ParameterError, match="lens_clearance"):
        ControllerConfig().replace(lens_clearance=-1.0)


def test_toml_table_with_path_in_errors():
    c = ControllerConfig.loads("[control]\nrcm_tolerance = 1e-5\ntask = 'position'\n")
    assert c.rcm_tolerance == 1e-5 and c.task == "position"
    with pytest.raises(ParameterError, match=r"control\.rcm_tolrance: unknown key"):
        ControllerConfig.loads("[control]\nrcm_tolrance = 1e-5\n")
    with pytest.raises(ParameterError, match=r"control\.lens_eta: times timestep"):
        ControllerConfig.loads("[control]\nlens_eta = 2000.0\n")
    with pytest.raises(ParameterError, match="file: not valid TOML"):
        ControllerConfig.loads("[control\n")


def test_load_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="file: cannot read"):
        ControllerConfig.load(tmp_path / "none.toml")
