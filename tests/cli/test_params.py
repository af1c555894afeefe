"""Parameter files on the command line: ``--robot`` before or after the subcommand, the whole
file validated on load (the force sensor's section too), misspelled keys named with the close
match."""

from __future__ import annotations

import difflib
import json
import tomllib

from hypothesis import given, settings, strategies as st
import pytest

from sheris import ParameterError, Robot
from sheris.cli.main import main, validate_sections
from sheris.model import params
from sheris.model.fields import SIMILARITY


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, f"the reference file no longer contains {old!r}"
    return text.replace(old, new, 1)


@pytest.mark.parametrize("argv", [
    ["--robot", "{path}", "info", "--json"],
    ["info", "--robot", "{path}", "--json"],
    ["info", "--json", "--robot", "{path}"],
])
def test_robot_before_or_after_the_subcommand(argv, reference_text, write_params, capsys):
    path = write_params(_edit(reference_text, 'name = "sher_iris"', 'name = "lab_robot"'))
    assert main([a.format(path=path) for a in argv]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "lab_robot"


def test_robot_after_nested_subcommands(reference_text, write_params, tmp_path, capsys):
    """``force simulate`` is two levels deep; the option is accepted there too, and one given
    after the subcommand wins over one given before."""
    path = write_params(_edit(reference_text, "noise_std = 1.5e-12", "noise_std = 0.0"))
    out = tmp_path / "s.csv"
    assert main(["--robot", "/nonexistent.toml", "force", "simulate", "samples", "--count", "2",
                 "-o", str(out), "--robot", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == 2 and out.exists()


def test_every_subcommand_accepts_robot_after_it():
    from sheris.cli.main import _leaf_parsers, build_parser

    parsers = list(_leaf_parsers(build_parser()))
    assert len(parsers) >= 12
    for p in parsers:
        assert "--robot" in p._option_string_actions, p.prog


@pytest.mark.parametrize("old, new, field", [
    ("noise_std = 1.5e-12", "noise_std = -1.5e-12", "force_sensor.noise_std"),
    ("saturation = 2.0e-9", 'saturation = "big"', "force_sensor.saturation"),
    ("drift_limit = 3.0e-10", "drift_limt = 3.0e-10", "force_sensor.estimator.drift_limit"),
    ("segment_positions = [0.0015, 0.025, 0.031]", "segment_positions = [0.0015, 0.025, 0.07]",
     "force_sensor.segment_positions[2]"),
])
def test_the_force_sensor_section_is_checked_by_every_command(reference_text, write_params,
                                                              cli_error, old, new, field):
    """``sheris --robot negnoise.toml info`` used to exit 0: only the force commands read the
    sensor's section."""
    path = str(write_params(_edit(reference_text, old, new)))
    for argv in (["--robot", path, "info"], ["fk", "0", "0", "0", "0", "0", "0", "0",
                                             "--robot", path], ["urdf", "--robot", path]):
        assert f"error: {field}: " in cli_error(*argv), argv


def test_the_model_layer_does_not_import_force():
    """The sections other areas own are validated from the command line (the layer above
    every area): model must not import force."""
    import subprocess
    import sys

    code = ("import sys, sheris.model.params as p; p.load(p.reference_path()); "
            "print(any(m.startswith('sheris.force') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"


def test_a_misspelled_key_is_named_with_its_match(reference_text, write_params, cli_error):
    path = write_params(_edit(reference_text, "shaft_length = 0.060", "shaft_lenght = 0.060"))
    with pytest.raises(ParameterError) as err:
        Robot.from_file(path)
    message = str(err.value)
    assert message == ("tool.shaft_length: missing; the table has 'shaft_lenght' (= 0.06): a "
                       "misspelling of 'shaft_length'?")
    assert "shaft_lenght" in cli_error("--robot", str(path), "info")


def test_an_unknown_optional_key_suggests_the_known_one(reference_text, write_params):
    """An optional key (a joint's origin) misspelled: unknown, with the match."""
    text = _edit(reference_text, "origin = {", "orgin = {")
    with pytest.raises(ParameterError, match=r"^joints\[0\]\.orgin: unknown key \(got .*\); "
                                             r"did you mean 'origin'\?$"):
        params.loads(text)
    text = _edit(reference_text, "[force_sensor]", "[force_sensr]")
    with pytest.raises(ParameterError, match=r"did you mean 'force_sensor'\?"):
        params.loads(text)
    # no false match for a key unlike any known one
    text = _edit(reference_text, "shaft_radius = 0.00045", "shaft_radius = 0.00045\ncolour = 1")
    with pytest.raises(ParameterError, match=r"^tool\.colour: unknown key \(got 1\)$"):
        params.loads(text)


def _leaf_keys(table, prefix=()):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _leaf_keys(value, prefix + (key,))
        elif not isinstance(value, list):
            yield prefix + (key,)


_REFERENCE = tomllib.loads(params.reference_path().read_text(encoding="utf-8"))
_KEYS = sorted(_leaf_keys(_REFERENCE))


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(_KEYS), st.integers(0, 10 ** 6))
def test_any_transposed_key_is_reported_by_name(key_path, seed):
    """Property: swapping two adjacent letters of any key of the reference file (the force
    sensor's included) gives an error naming the field or the misspelled key and, when they
    are alike enough by difflib's ratio (the oracle), both."""
    *where, key = key_path
    if len(key) < 4:
        return
    i = 1 + seed % (len(key) - 2)
    typo = key[:i] + key[i + 1] + key[i] + key[i + 2:]
    if typo == key:
        return
    data = json.loads(json.dumps(_REFERENCE))  # a deep copy
    table = data
    for part in where:
        table = table[part]
    table[typo] = table.pop(key)
    with pytest.raises(ParameterError) as err:
        validate_sections(params.from_dict(data))
    message = str(err.value)
    assert message.startswith(".".join(where + [key]) + ":") or typo in message, message
    if difflib.SequenceMatcher(None, typo, key).ratio() >= SIMILARITY:
        assert repr(key) in message and typo in message, message
