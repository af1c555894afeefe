"""The reference vectors computed from robot-model.md (tests/data/kinematics-vectors.json)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from parameter_files import DATA

VECTORS = json.loads((DATA / "kinematics-vectors.json").read_text(encoding="utf-8"))
CASES = VECTORS["cases"]
TOL = 1e-12


def test_eye_placement(robot):
    np.testing.assert_allclose(robot.eye.instrument_trocar_in_base, VECTORS["trocar_in_base"],
                               rtol=0, atol=TOL)
    np.testing.assert_allclose(robot.eye.centre_in_base, VECTORS["eye_center_in_base"],
                               rtol=0, atol=TOL)


@pytest.mark.parametrize("case", CASES, ids=[f"case{i}" for i in range(len(CASES))])
def test_case(robot, case):
    q = np.array(case["q"])
    np.testing.assert_allclose(robot.forward(q), case["tip_pose"], rtol=0, atol=TOL)
    q_eye, rcm_error = robot.to_eye(q)
    np.testing.assert_allclose(q_eye, case["eye"], rtol=0, atol=TOL)
    assert abs(rcm_error - case["rcm_error"]) <= TOL


def test_batch_matches_cases(robot):
    Q = np.array([c["q"] for c in CASES])
    np.testing.assert_allclose(robot.forward_batch(Q), [c["tip_pose"] for c in CASES],
                               rtol=0, atol=TOL)
    q_eye, rcm_error = robot.to_eye_batch(Q)
    np.testing.assert_allclose(q_eye, [c["eye"] for c in CASES], rtol=0, atol=TOL)
    np.testing.assert_allclose(rcm_error, [c["rcm_error"] for c in CASES], rtol=0, atol=TOL)
