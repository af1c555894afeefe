"""The kinematics commands of the ``sheris`` CLI: JSON values against the API, readable output,
and bad input (one-line error naming the field, exit code 2)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sheris.cli.main import main
from sheris.description import full_joint_names, to_urdf
from sheris.kinematics import EYE_COORDINATES

Q = [0.01, -0.02, 0.005, 0.3, -0.2, 0.4, -0.5]


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


# ---- info -----------------------------------------------------------------------------------

def test_info_json(capsys, robot):
    d = run_json(capsys, "info")
    assert d["name"] == robot.params.name
    assert [j["name"] for j in d["joints"]] == list(robot.joint_names)
    np.testing.assert_array_equal([j["lower"] for j in d["joints"]], robot.lower)
    np.testing.assert_array_equal([j["upper"] for j in d["joints"]], robot.upper)
    np.testing.assert_array_equal([j["velocity"] for j in d["joints"]], robot.velocity_limit)
    assert [j["unit"] for j in d["joints"]] == ["m"] * 3 + ["rad"] * 4
    eye = robot.eye
    np.testing.assert_array_equal(d["eye"]["centre_in_base"], eye.centre_in_base)
    np.testing.assert_array_equal(d["eye"]["instrument_trocar_in_base"],
                                  eye.instrument_trocar_in_base)
    np.testing.assert_array_equal(d["eye"]["light_pipe_trocar_in_base"],
                                  eye.light_pipe_trocar_in_base)
    np.testing.assert_array_equal(d["eye"]["lens"]["semi_axes"], eye.lens_semi_axes)
    np.testing.assert_array_equal(d["eye"]["light_pipe"]["tip_in_base"],
                                  eye.light_pipe_tip_in_base)
    snake = robot.params.snake
    assert d["snake"]["joint_count"] == snake.joint_count
    assert d["snake"]["virtual_joints"] == 2 * snake.joint_count
    assert d["snake"]["length"] == snake.length
    assert d["tool"]["shaft_length"] == robot.params.tool.shaft_length


def test_info_readable(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    for text in ("sher_iris", "snake_pitch", "-50", "+60", "mm", "°", "instrument trocar",
                 "lens", "light pipe", "12.000 mm"):
        assert text in out


def test_info_readable_shows_joint_origins(capsys, offset_robot):
    assert main(["info"]) == 0
    assert "Origins" not in capsys.readouterr().out  # none on the nominal robot
    assert main(["--robot", offset_robot.params.source, "info"]) == 0
    out = capsys.readouterr().out
    roll = offset_robot.params.joints[3].origin
    xyz = ", ".join(f"{x * 1e3:+.3f}" for x in roll.xyz)
    rpy = ", ".join(f"{np.degrees(a):+.3f}" for a in roll.rpy)
    assert f"sher_roll:   xyz ({xyz}) mm, rpy ({rpy})°" in out
    assert "tool mount:" in out


def test_info_of_another_file(capsys, reference_text, write_params):
    path = write_params(reference_text.replace('name = "sher_iris"', 'name = "lab_robot"'))
    d = run_json(capsys, "--robot", str(path), "info")
    assert d["name"] == "lab_robot"
    assert d["source"] == str(path)


# ---- fk -------------------------------------------------------------------------------------

def test_fk_json(capsys, robot):
    d = run_json(capsys, "fk", *map(str, Q))
    T = robot.forward(Q)
    np.testing.assert_array_equal(d["tip_in_base"], T)
    np.testing.assert_array_equal(d["tip_position_in_base"], T[:3, 3])
    np.testing.assert_allclose(d["tip_position_in_eye"], T[:3, 3] - robot.eye.centre_in_base,
                               rtol=0, atol=1e-17)
    np.testing.assert_array_equal(np.array(d["tip_in_eye"])[:3, :3], T[:3, :3])
    np.testing.assert_array_equal(d["tip_direction"], T[:3, 2])
    q_eye, rcm = robot.to_eye(Q)
    assert list(d["eye_coordinates"]) == list(EYE_COORDINATES)
    np.testing.assert_array_equal(list(d["eye_coordinates"].values()), q_eye)
    assert d["rcm_error"] == rcm
    assert d["q"] == dict(zip(robot.joint_names, Q))
    assert d["within_limits"] is True
    assert d["tip_depth_inside_eye"] == pytest.approx(robot.eye.depth_inside(T[:3, 3]))


def test_fk_readable(capsys):
    assert main(["fk", *map(str, Q)]) == 0
    out = capsys.readouterr().out
    assert "+10.0000 mm" in out and "-28.6479°" in out  # sher_x, snake_pitch
    assert "RCM error: 35.276968 mm" in out
    assert "Eye coordinates: dist -4.4634 mm" in out


def test_fk_outside_limits_is_reported(capsys):
    d = run_json(capsys, "fk", "0", "0", "0", "0", "0", "0", "1.0")
    assert d["within_limits"] is False
    main(["fk", "0", "0", "0", "0", "0", "0", "1.0"])
    assert "outside the limits" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["fk", "1", "2", "3"], "q: expected 7 numbers (got 3"),
    (["fk", "0", "0", "0", "0", "0", "abc", "0"], "q[5]: not a number (got 'abc')"),
    (["fk", "0", "0", "0", "0", "0", "nan", "0"], "q: must be finite (got [0.0, 0.0, 0.0, 0.0, "
                                                  "0.0, nan, 0.0])"),
    (["fk", "0", "0", "0", "0", "0", "inf", "0"], "q: must be finite"),
])
def test_fk_bad_input(argv, message, cli_error):
    err = cli_error(*argv)
    assert err.startswith("sheris fk: error: ")
    assert message in err


def test_bad_parameter_file(reference_text, write_params, cli_error):
    path = write_params(reference_text.replace("rolling_radius = 0.00005",
                                               "rolling_radius = -1.0"))
    err = cli_error("--robot", str(path), "fk", *map(str, Q))
    assert "snake.rolling_radius: must be > 0 (got -1.0)" in err
    err = cli_error("--robot", str(path.parent / "missing.toml"), "info")
    assert "file: cannot read" in err


# ---- urdf -----------------------------------------------------------------------------------

def test_urdf_stdout(capsys, robot):
    assert main(["urdf"]) == 0
    out = capsys.readouterr().out
    assert out == to_urdf(robot.params)
    assert ET.fromstring(out).get("name") == robot.params.name


def test_urdf_file(capsys, robot, tmp_path):
    path = tmp_path / "sher_iris.urdf"
    assert main(["urdf", "-o", str(path)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert path.read_text(encoding="utf-8") == to_urdf(robot.params)
    d = run_json(capsys, "urdf", "-o", str(path))
    assert d["path"] == str(path) and d["urdf"] is None
    assert d["movable_joints"] == list(full_joint_names(robot.params))
    assert d["actuated_joints"] == list(robot.joint_names)


def test_urdf_json_inline(capsys, robot):
    d = run_json(capsys, "urdf")
    assert d["urdf"] == to_urdf(robot.params)


def test_urdf_unwritable(tmp_path, cli_error):
    err = cli_error("urdf", "-o", str(tmp_path / "no" / "dir" / "x.urdf"))
    assert "urdf" in err and "x.urdf" in err


# ---- ik -------------------------------------------------------------------------------------

TARGET = [0.0005, -0.001, -0.011]  # m in E, near the posterior pole
DIRECTION = [0.1, -0.05, -1.0]     # not normalised on purpose


def test_ik_json(capsys, robot):
    d = run_json(capsys, "ik", *map(str, TARGET + DIRECTION))
    result = robot.solve_ik(TARGET, DIRECTION)
    assert d["converged"] is True and result.converged
    assert d["status"] == result.status == "converged"
    assert d["iterations"] == result.iterations
    np.testing.assert_array_equal(list(d["q"].values()), result.q)
    assert list(d["q"]) == list(robot.joint_names)
    assert d["position_error"] == result.position_error
    assert d["direction_error"] == result.direction_error
    unit = np.array(DIRECTION) / np.linalg.norm(DIRECTION)
    np.testing.assert_allclose(d["target"]["direction_in_eye"], unit, rtol=0, atol=1e-16)
    # the independent check, from q by forward kinematics
    T = robot.forward(result.q)
    np.testing.assert_allclose(d["tip_position_in_eye"], T[:3, 3] - robot.eye.centre_in_base,
                               atol=1e-17)
    assert d["check"]["position_error"] <= 1e-7
    assert d["check"]["direction_error"] <= 1e-6
    assert d["check"]["rcm_error"] <= 1e-12
    assert d["check"]["within_limits"] is True
    assert 0 < d["solve_time"] < 0.1  # seconds


def test_ik_seed_and_position_only(capsys, robot):
    seed = robot.solve_ik(TARGET, DIRECTION).q
    d = run_json(capsys, "ik", *map(str, TARGET + DIRECTION), "--seed", *map(str, seed))
    np.testing.assert_array_equal(list(d["q"].values()),
                                  robot.solve_ik(TARGET, DIRECTION, seed=seed).q)
    assert d["seed"] == dict(zip(robot.joint_names, seed.tolist()))
    d = run_json(capsys, "ik", *map(str, TARGET), "--position-only")
    result = robot.solve_ik_position(TARGET)
    np.testing.assert_array_equal(list(d["q"].values()), result.q)
    assert d["target"]["direction_in_eye"] is None and d["check"]["direction_error"] is None
    assert d["converged"] is True and d["check"]["position_error"] <= 1e-7


def test_ik_readable(capsys):
    assert main(["ik", *map(str, TARGET + DIRECTION)]) == 0
    out = capsys.readouterr().out
    assert "converged after" in out and "µs" in out and "within limits: True" in out


def test_ik_readable_position_only(capsys):
    assert main(["ik", *map(str, TARGET), "--position-only"]) == 0
    out = capsys.readouterr().out
    assert "converged after" in out and "within limits: True" in out
    assert "direction" not in out  # no direction target, so no direction residual


def test_ik_unreachable_exit_1(capsys, robot):
    argv = ["ik", "0", "0", "0.02", "0", "0", "1"]  # outside the eye
    assert main([*argv, "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["converged"] is False and d["status"] == "outside_eye"
    q = np.array(list(d["q"].values()))
    assert np.all(np.isfinite(q)) and robot.within_limits(q)


@pytest.mark.parametrize("argv, message", [
    (["ik", "0", "0", "-0.011", "0", "0"], "target: expected 6 numbers (got 5"),
    (["ik", "0", "0", "-0.011", "0", "0", "-1", "--position-only"],
     "target: expected 3 numbers (got 6"),
    (["ik", "0", "0", "-0.011", "0", "0", "0"], "direction: must be a non-zero finite vector"),
    (["ik", "0", "nan", "-0.011", "0", "0", "-1"], "position: must be finite"),
    (["ik", "0", "0", "-0.011", "0", "0", "-1", "--seed", "0", "0", "0", "0", "0", "0", "x"],
     "seed[6]: not a number (got 'x')"),
    (["ik", "0", "0", "-0.011", "0", "0", "-1", "--seed", "0", "0", "0", "0", "0", "0", "nan"],
     "seed: must be finite"),
])
def test_ik_bad_input(argv, message, cli_error):
    err = cli_error(*argv)
    assert err.startswith("sheris ik: error: ")
    assert message in err


# ---- tour -----------------------------------------------------------------------------------

def test_tour_json(capsys, robot):
    d = run_json(capsys, "tour")
    assert d["robot"]["name"] == robot.params.name
    assert len(d["solves"]) >= 3
    R = robot.eye.radius
    for s in d["solves"]:
        p = np.array(s["position_in_eye"])
        assert np.linalg.norm(p) == pytest.approx(R - d["depth_inside_retina"], abs=1e-15)
        np.testing.assert_allclose(s["direction_in_eye"], p / np.linalg.norm(p), atol=1e-15)
        assert s["converged"] is True, s
        q = np.array(list(s["q"].values()))
        T = robot.forward(q)
        assert np.linalg.norm(robot.eye.to_eye(T[:3, 3]) - p) <= 1e-7
        assert np.arccos(min(1.0, T[:3, 2] @ s["direction_in_eye"])) <= 1e-6 + 1e-8
        assert robot.to_eye(q)[1] <= 1e-12 and robot.within_limits(q)
        assert s["solve_time"] > 0
    assert d["batch"]["converged"] == d["batch"]["targets"] == len(d["solves"])
    assert d["batch"]["time_per_target"] == pytest.approx(d["batch"]["time"] / len(d["solves"]))


def test_tour_readable(capsys):
    assert main(["tour"]) == 0
    out = capsys.readouterr().out
    assert "IK: targets 1.0 mm inside the retina" in out
    assert out.count("converged") >= 6 and "per target" in out


def test_ik_seed_count_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["ik", "0", "0", "-0.011", "0", "0", "-1", "--seed", "0", "0"])
    assert info.value.code == 2
    assert "--seed" in capsys.readouterr().err


def test_ik_with_another_parameter_file(capsys, offset_robot):
    d = run_json(capsys, "--robot", offset_robot.params.source, "ik",
                 *map(str, TARGET + DIRECTION))
    np.testing.assert_array_equal(list(d["q"].values()),
                                  offset_robot.solve_ik(TARGET, DIRECTION).q)
    assert d["converged"] is True and d["check"]["position_error"] <= 1e-7


def test_negative_numbers_in_exponent_notation(capsys, robot):
    q = [1e-3, -2e-3, -1.5E-2, -0.1, 0.2, -3e-1, 0.0]
    d = run_json(capsys, "fk", *(format(v, "e") for v in q))
    assert list(d["q"].values()) == q
    d = run_json(capsys, "ik", "-5e-4", "1e-3", "-1.1e-2", "0", "0", "-1", "--seed",
                 *(format(v, "e") for v in q))
    assert list(d["seed"].values()) == q


def test_closed_pipe_is_not_a_traceback(tmp_path):
    """`sheris urdf --json | head`: a reader that stops early ends the command quietly."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "sheris.cli.main", "urdf", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader goes away before the command writes
    _, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err
    assert proc.returncode == 1
