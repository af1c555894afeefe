"""Fixtures shared by the whole test suite: the reference robot and modified parameter files."""

from __future__ import annotations

import numpy as np
import pytest

from sheris import Robot
from sheris.cli.main import main as cli_main
from sheris.model.params import reference_path

from parameter_files import DATA, random_offsets, with_origins  # noqa: F401 (also the tests')


@pytest.fixture(scope="session")
def robot() -> Robot:
    """The nominal robot of the shipped parameter file."""
    return Robot.reference()


@pytest.fixture(scope="session")
def reference_text() -> str:
    """The TOML text of the shipped parameter file."""
    return reference_path().read_text(encoding="utf-8")


@pytest.fixture(scope="session")
def offset_robot(tmp_path_factory, reference_text) -> Robot:
    """A robot read from a parameter file with random non-zero origins on SHER's joints and the
    tool mount (seeded, so reproducible)."""
    path = tmp_path_factory.mktemp("params") / "offsets.toml"
    path.write_text(with_origins(reference_text, random_offsets(np.random.default_rng(20240))),
                    encoding="utf-8")
    return Robot.from_file(path)


@pytest.fixture
def write_params(tmp_path):
    """Write a parameter file text to a fresh file; returns its path."""
    def write(text: str, name: str = "robot.toml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path
    return write


@pytest.fixture(scope="session", params=["nominal", "offsets"])
def any_robot(request) -> Robot:
    """Each test using it runs on the nominal robot and on the one with random joint origins."""
    return request.getfixturevalue("robot" if request.param == "nominal" else "offset_robot")


@pytest.fixture
def cli_error(capsys):
    """Run ``sheris ARGV...`` expecting a user error: exit code 2 and one line on stderr (no
    traceback); returns that line."""

    def run(*argv):
        code = cli_main(list(argv))
        err = capsys.readouterr().err
        assert code == 2
        assert err.count("\n") == 1, err  # one line, no traceback
        return err

    return run


#: Tests that take long (whole simulated trajectories, subprocesses, roadmaps), by node id
#: prefix: marked ``slow`` here, in one place, so that ``make test-fast`` (``pytest -m "not
#: slow"``) runs the rest in under 2 minutes on 2 cores; ``make test`` runs them all.
SLOW = (
    "tests/control/test_teleop_golden.py::test_every_cycle_reproduces_the_recording",
    "tests/cli/test_long_runs.py::test_the_per_sample_estimate_bounds_the_real_peak",
    "tests/cli/test_long_runs.py::test_ctrl_c_stops",
    "tests/cli/test_long_runs.py::test_ctrl_c_between_evaluate_trajectories",
    "tests/cli/test_figures.py",
    "tests/control/test_planned_execution.py",
    "tests/control/test_evaluation.py::test_evaluate_saves_runs_and_report_rebuilds_from_them",
    "tests/control/test_evaluation.py::test_report_from_the_saved_run_is_self_contained",
    "tests/planning/test_roadmap.py::test_batched_edge_checks_equal_checks_inside_ompl",
    "tests/planning/test_roadmap.py::test_roadmap_milestones_and_edges_are_valid",
    "tests/control/test_fault_campaign.py::test_ci_subset_of_200_streams_passes",
    "tests/control/test_keepout_segments.py",
    "tests/control/test_cycle_bound.py",
    "tests/control/test_cycle_core.py::test_the_core_cycle_on_random_states",
    "tests/force/test_monitor.py::test_every_grating_fault_is_flagged_within_100_samples",
    "tests/force/test_monitor.py::test_property_any_fault_any_onset",
    "tests/ros2/test_serve.py",
    "tests/ros2/test_teleop.py",
    "tests/ros2/test_realtime.py::test_the_topic_writer_publishes_the_rows[process]",
    "tests/ros2/test_realtime.py::test_the_publisher_process_exits_when_the_server_is_killed",
    "tests/view/test_browser.py",
    "tests/view/test_gizmo.py::test_the_mapping_takes_the_gizmo_pose_as_the_target",
    "tests/ros2/test_boundary.py",
    "tests/logs/test_live.py",
    "tests/control/test_teleop_fuzz.py::test_fuzzed_streams_never_crash_the_session",
    "tests/control/test_fault_campaign.py::test_results_do_not_depend_on_the_worker_count",
    "tests/control/test_fault_campaign.py::test_cli_prints_the_table_as_json",
    "tests/control/test_fault_campaign.py::test_a_watchdog_that_never_holds_fails_the_campaign",
    # one of the four core-vs-oracle QP cases stays in the quick subset
    "tests/control/test_constraints.py::test_core_qp_equals_the_numpy_oracle[offsets-pose]",
    "tests/control/test_constraints.py::test_core_qp_equals_the_numpy_oracle[nominal-",
    "tests/control/test_report_labels.py::test_time_panels_are_labelled",
    "tests/planning/test_validity.py::test_margins_match_the_brute_force_oracle",
    "tests/kinematics/test_ik.py::test_position_only_matches_scipy[reference]",
    "tests/cli/test_run_files.py::test_fuzzed_run_files_never_give_a_traceback",
    "tests/sim/test_plant_snake.py::test_identification_recovers_known_parameters",
    "tests/sim/test_cooperative_sim.py::test_adaptive_term_keeps_the_sclera_force_under",
    "tests/sim/test_cooperative_sim.py::test_tremor_attenuation_by_an_independent_fft",
    "tests/sim/test_cooperative_sim.py::test_a_grating_dying_mid_run_makes_the_term_hold",
    "tests/cli/test_cooperative_cli.py::test_json_prints_both_runs_of_a_trajectory",
    "tests/test_docs.py::test_python_snippets_run[studies.md]",
    "tests/planning/test_geometry.py::test_segment_ellipsoid_bound_is_a_tight_lower_bound",
    "tests/planning/test_timing.py::test_the_trajectory_runs_in_the_simulation",
    "tests/control/test_teleop_io.py::test_the_key_legend_names_the_axes_the_screen_shows",
    "tests/sim/test_cooperative_sim.py::test_the_html_report_has_the_table_and_the_figures",
    "tests/control/test_cooperative_core.py::test_the_core_equals_the_reference_step_by_step",
)


#: Tests that measure wall time or run real-time loops, servers and worker pools (DDS, the
#: browser, paced loops, Ctrl-C timing): marked ``serial``; ``make test`` runs them alone first,
#: then the rest on two pytest-xdist workers, so that a second test process never competes with
#: a test that times something.
SERIAL = (
    "tests/ros2/",
    "tests/view/",
    "tests/logs/test_live.py",
    "tests/control/test_cycle_bound.py",
    "tests/control/test_fault_campaign.py",
    "tests/cli/test_long_runs.py",
    "tests/sim/test_api.py",
    "tests/study/test_engines.py",
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
        if item.nodeid.startswith(SERIAL):
            item.add_marker(pytest.mark.serial)
