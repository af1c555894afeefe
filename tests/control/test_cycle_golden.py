"""The fast control cycle against the former one: the recorded outputs of
``cycle_golden.py`` (fixed-seed jumping states, a plant following a moving target, a plant pushed
at an infeasible target; three configurations) are reproduced to 1e-12 (the jumping states' few
ill-conditioned QPs to 2e-10, see JUMP_ATOL), with the same statuses and solver iterations (the
jumping states' within JUMP_ITERATIONS), and
the QP data the core builds is the recorded data to rounding."""

import numpy as np
import pytest

from sheris.control import Controller
from sheris.control.controller import STATUSES
from sheris.control.qp import DaqpQP

from .cycle_golden import CONFIGS, PATH, PROBLEM_STRIDE, QP_FIELDS, target_of

ATOL = 1e-12
#: The first JUMPS cycles are random jumping states. A few of their QPs are ill-conditioned (a
#: nearly degenerate active set): there a relative change of 1e-16 in the QP data (the core's
#: lens distances, now converged in fewer Newton steps, differ from the former ones in the last
#: bit) moves the command by up to ~1e-10 (one cycle of 80: 1.5e-11 rad/s, 8.6e-11 rad/s under
#: the position task). Their QP data is compared at rounding level like every other cycle's.
JUMPS, JUMP_ATOL, JUMP_ITERATIONS = 80, 2e-10, 3


@pytest.fixture(scope="module")
def golden():
    with np.load(PATH) as z:
        return {k: z[k] for k in z.files}


def _replay(robot, config, rec, data=None):
    controller = Controller(robot, config)
    data = controller.new_data() if data is None else data
    for k, (q, row) in enumerate(zip(rec["q"], rec["target"])):
        yield k, controller, data, controller.step(data, q, target_of(row))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_cycle_reproduces_the_recorded_commands(robot, golden, name):
    rec = {k.split("/", 1)[1]: v for k, v in golden.items() if k.startswith(name + "/")}
    assert len(rec["q"]) == 310
    for k, controller, data, out in _replay(robot, CONFIGS[name], rec):
        assert STATUSES.index(out.status) == rec["status"][k], (k, out.message)
        if k == 0:  # a cold start: since the cold working set has the slacks' bounds active
            # (DaqpQP's cold_lower) it takes at most the recorded iterations (30 -> 28 once)
            assert out.iterations <= rec["iterations"][k], k
        elif k < JUMPS:
            # the same nearly degenerate QPs: on another CPU (seen on an AMD EPYC) the last
            # bits of their data differ and DAQP may take another way through the active set
            # (22 against 24 iterations once, the command the same to 1e-15)
            assert abs(out.iterations - rec["iterations"][k]) <= JUMP_ITERATIONS, k
        else:
            assert out.iterations == rec["iterations"][k], k
        np.testing.assert_allclose(out.qd, rec["qd"][k], rtol=0,
                                   atol=JUMP_ATOL if k < JUMPS else ATOL, err_msg=str(k))
        np.testing.assert_allclose(out.slack, rec["slack"][k], rtol=0, atol=ATOL)
        np.testing.assert_allclose(tuple(out.clearances), rec["clearances"][k], rtol=0,
                                   atol=ATOL)
        np.testing.assert_allclose((out.position_error, out.direction_error),
                                   rec["errors"][k], rtol=0, atol=ATOL)
        if k % PROBLEM_STRIDE == 0:
            for field, a in zip(QP_FIELDS, data.problem):
                expected = rec[field][k // PROBLEM_STRIDE]
                np.testing.assert_allclose(a, expected, rtol=1e-12, atol=1e-12 * max(
                    1.0, float(np.max(np.abs(expected)))), err_msg=f"{field} at cycle {k}")


class _CopyingDaqp(DaqpQP):
    """The former solver glue: the QP copied from the core's read-only views into DAQP's own
    buffers every cycle (the solver not bound to the workspace)."""

    def __init__(self, controller):
        c = controller.config
        super().__init__(11, 18, c.solver_tolerance, c.solver_max_iterations,
                         cold_lower=range(7, 11))


def test_the_bound_solver_gives_the_copying_solver_s_commands(robot, golden):
    """DAQP reading the core's buffers in place and DAQP fed copies: the same commands, bit for
    bit, on every recorded cycle (the warm starts included)."""
    rec = {k.split("/", 1)[1]: v for k, v in golden.items() if k.startswith("default/")}
    controller = Controller(robot, CONFIGS["default"])
    copying = controller.new_data()
    copying.qp = _CopyingDaqp(controller)
    assert not copying.qp.bound
    fast = controller.new_data()
    assert fast.qp.bound
    for q, row in zip(rec["q"], rec["target"]):
        t = target_of(row)
        a, b = controller.step(fast, q, t), controller.step(copying, q, t)
        assert a.status == b.status and a.iterations == b.iterations
        np.testing.assert_array_equal(a.qd, b.qd)


def test_the_bound_buffers_are_the_workspace_s_qp(robot):
    """solver_buffers are views of the very memory the read-only problem views show, in DAQP's
    layout (the bounds on x, then the rows'), and binding buffers of another size is refused."""
    controller = Controller(robot)
    data = controller.new_data()
    H, g, C, upper, lower = data.workspace.solver_buffers
    ws = data.workspace
    assert H.flags.writeable and np.shares_memory(H, ws.H) and np.shares_memory(C, ws.C)
    assert np.shares_memory(upper, ws.u) and np.shares_memory(lower, ws.lower)
    np.testing.assert_array_equal(upper, np.concatenate((ws.upper, ws.u)))
    np.testing.assert_array_equal(lower[:11], ws.lower)
    assert np.all(lower[11:] == -1e20)  # the rows have no lower bound
    with pytest.raises(ValueError, match=r"buffers: expected H \(11, 11\)"):
        data.qp.bind(data.problem, (np.eye(3), g, C, upper, lower))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_daqp_called_from_the_core_equals_its_python_interface(robot, golden, name):
    """The default solver calls daqp's C functions from the core; the same solver through
    daqp's Python interface (the path before) gives the same statuses, iterations, commands
    and slacks bit for bit on every recorded cycle (the jumping states' cold restarts and the
    infeasible targets' relaxed cycles included), and the same solution x of each solve."""
    rec = {k.split("/", 1)[1]: v for k, v in golden.items() if k.startswith(name + "/")}
    controller = Controller(robot, CONFIGS[name])
    direct, interface = controller.new_data(), controller.new_data()
    if direct.qp.name != "daqp":
        pytest.skip("not a DAQP configuration")
    assert direct.qp._direct is not None  # the installed daqp is the one the core knows
    interface.qp._direct = None
    statuses = set()
    for q, row in zip(rec["q"], rec["target"]):
        t = target_of(row)
        a, b = controller.step(direct, q, t), controller.step(interface, q, t)
        assert (a.status, a.iterations, a.message) == (b.status, b.iterations, b.message)
        assert a.qd.tobytes() == b.qd.tobytes() and a.slack.tobytes() == b.slack.tobytes()
        statuses.add(a.status)
        xa, sa, ia = direct.qp.solve(*direct.problem)  # the same QP again, warm
        xb, sb, ib = interface.qp.solve(*interface.problem)
        assert (sa, ia) == (sb, ib) and xa.tobytes() == xb.tobytes()
    assert "ok" in statuses


def test_another_daqp_release_goes_through_its_python_interface(robot, monkeypatch):
    """The core knows DAQP 0.11.0's C structures only: with any other release installed the
    solver takes daqp's Python interface (still bound to the workspace) and still solves."""
    from importlib import metadata

    from sheris.control import qp as qp_module

    real = metadata.version
    monkeypatch.setattr(metadata, "version",
                        lambda name: "0.12.0" if name == "daqp" else real(name))
    assert qp_module.direct_daqp_library() is None
    controller = Controller(robot)
    data = controller.new_data()
    assert data.qp.bound and data.qp._direct is None
    monkeypatch.undo()
    assert qp_module.direct_daqp_library() is not None
