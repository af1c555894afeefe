"""Where the view draws the eye and the tool, against the model: the parameter file's own numbers
(an independent oracle: the sphere, the trocars' angles, the lens, the light pipe), the MJCF
scene the simulation runs, the kinematics' tip; and the live server's nodes placed there."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from sheris.view import EyeScene, ToolPose, parse_address
from sheris.geometry.meshes import sphere_cap
from sheris.view.scene import LIGHT_CONE_HALF_ANGLE

from view_client import Client, wait_for

#: The shipped file's eye (sher_iris.toml), in mm and rad, copied here as the oracle.
RADIUS, POLAR = 12.0, 0.7908308327370451
AZIMUTH = {"instrument": math.radians(30.0), "light_pipe": math.radians(150.0)}
LENS_CENTRE, LENS_AXES = (0.0, 0.0, 7.0), (4.5, 4.5, 2.0)
PIPE_INSERTION, PIPE_RADIUS = 8.0, 0.25


def _on_sphere(azimuth, polar=POLAR, radius=RADIUS):
    return radius * np.array([math.sin(polar) * math.cos(azimuth),
                              math.sin(polar) * math.sin(azimuth), math.cos(polar)])


def test_the_eye_in_mm_from_the_parameter_file(robot):
    e = EyeScene.of(robot)
    assert e.radius == pytest.approx(RADIUS) and e.retina_margin == pytest.approx(0.3)
    assert np.allclose(e.instrument_trocar, _on_sphere(AZIMUTH["instrument"]), atol=1e-9)
    assert np.allclose(e.light_pipe_trocar, _on_sphere(AZIMUTH["light_pipe"]), atol=1e-9)
    assert np.allclose(e.lens_centre, LENS_CENTRE) and np.allclose(e.lens_semi_axes, LENS_AXES)
    towards_pole = np.array([0.0, 0.0, -RADIUS]) - e.light_pipe_trocar
    tip = e.light_pipe_trocar + PIPE_INSERTION * towards_pole / np.linalg.norm(towards_pole)
    assert np.allclose(e.light_pipe_tip, tip, atol=1e-9)
    assert e.light_pipe_radius == pytest.approx(PIPE_RADIUS)
    # the microscope looks down the optical axis (+z of E) at the eye centre
    assert np.allclose(e.microscope_position[:2], 0.0) and e.microscope_position[2] > RADIUS


def test_the_eye_matches_the_simulated_scene(robot):
    from sheris.sim import Simulation

    sim = Simulation(robot)
    m, e = sim.model, EyeScene.of(robot)
    assert np.allclose(m.geom("lens").pos * 1e3, e.lens_centre, atol=1e-9)
    assert np.allclose(m.geom("lens").size * 1e3, e.lens_semi_axes, atol=1e-9)
    assert m.geom("sclera").size[0] * 1e3 == pytest.approx(e.radius)
    assert np.allclose(m.site("instrument_trocar").pos * 1e3, e.instrument_trocar, atol=1e-9)
    assert np.allclose(m.site("light_pipe_trocar").pos * 1e3, e.light_pipe_trocar, atol=1e-9)


def test_a_changed_eye_moves_the_view(tmp_path: Path):
    """Nothing is drawn from a number of the view's own: another file, another scene."""
    from sheris import Robot
    from sheris.model.params import reference_path

    text = reference_path().read_text(encoding="utf-8")
    text = text.replace("centre = [0.0, 0.0, 0.007]", "centre = [0.0005, 0.0, 0.0065]")
    text = text.replace("insertion = 0.008", "insertion = 0.006")
    path = tmp_path / "robot.toml"
    path.write_text(text, encoding="utf-8")
    e = EyeScene.of(Robot.from_file(path))
    assert np.allclose(e.lens_centre, (0.5, 0.0, 6.5))
    assert np.linalg.norm(e.light_pipe_tip - e.light_pipe_trocar) == pytest.approx(6.0)


def test_the_light_cone_reaches_the_retina_from_the_pipe_tip(robot):
    e = EyeScene.of(robot)
    v, f = e.light_cone(segments=24)
    assert np.allclose(v[0], e.light_pipe_tip) and f.shape == (24, 3) and f.max() == 24
    axis_end = v[1:].mean(axis=0)
    assert np.linalg.norm(axis_end) == pytest.approx(e.radius, rel=1e-9)
    d = (axis_end - v[0]) / np.linalg.norm(axis_end - v[0])
    assert np.allclose(d, e.light_pipe_direction)
    angles = [math.acos(float((p - v[0]) @ d) / np.linalg.norm(p - v[0])) for p in v[1:]]
    assert np.allclose(angles, LIGHT_CONE_HALF_ANGLE)


def test_the_retina_cap_lies_on_its_sphere():
    v, f = sphere_cap(11.9, 1.0, rings=6, sectors=12)
    assert np.allclose(np.linalg.norm(v, axis=1), 11.9)
    polar = np.arccos(v[:, 2] / 11.9)
    assert polar.min() >= 1.0 - 1e-12 and f.max() == len(v) - 1 and f.min() == 0


def test_the_cap_faces_outward_or_inward_as_asked():
    """Each triangle's normal (right-hand winding) against its centroid's direction from the
    sphere's centre: outward for the view's cap, inward for the MJCF retina (seen from inside)."""
    for inward, sign in ((False, 1.0), (True, -1.0)):
        v, f = sphere_cap(11.9, 1.0, rings=6, sectors=12, inward=inward)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        normal = np.cross(b - a, c - a)
        assert np.all(sign * np.einsum("ij,ij->i", normal, a + b + c) > 0.0)


def test_the_tool_from_the_link_frames(robot):
    from sheris.teleop import start_configuration

    q = start_configuration(robot)
    tool = ToolPose.of(robot, q)
    tip = (robot.forward(q)[:3, 3] - robot.eye.centre_in_base) * 1e3
    assert np.allclose(tool.tip, tip, atol=1e-9) and np.allclose(tool.snake[-1], tip)
    assert np.linalg.norm(tool.shaft_end - tool.shaft_start) == pytest.approx(60.0)
    p = robot.params.snake
    length = p.joint_count * (2 * p.rolling_radius + p.link_length) + p.tip_length
    assert np.linalg.norm(np.diff(tool.snake, axis=0), axis=1).sum() == pytest.approx(
        length * 1e3, rel=1e-6)
    # the shaft passes the RCM (the start pose is on it)
    a, b = tool.shaft_start, tool.shaft_end
    rcm = EyeScene.of(robot).instrument_trocar
    u = (b - a) / np.linalg.norm(b - a)
    assert np.linalg.norm(np.cross(rcm - a, u)) < 1e-3


def test_the_server_places_its_nodes_there_and_the_presets_aim_the_camera(robot):
    from sheris.teleop import TeleopSession
    from sheris.view import from_session
    from sheris.view.server import LiveView

    view = LiveView(robot, "127.0.0.1", 0)
    client = None
    try:
        e = view.eye
        s = view.server.scene
        assert view.url == f"http://127.0.0.1:{view.port}" and view.port > 0
        nodes = s._handle_from_node_name
        assert np.allclose(nodes["/eye/lens"].position, e.lens_centre)
        assert np.allclose(nodes["/eye/lens"].scale, e.lens_semi_axes)
        assert np.allclose(nodes["/eye/rcm"].position, e.instrument_trocar)
        session = TeleopSession(robot, force_every=1)
        session.advance(())
        frame = from_session(session)
        view.draw(frame)
        tool = ToolPose.of(robot, frame.q)
        assert np.allclose(nodes["/tool/tip"].position, tool.tip)
        axis = np.asarray(nodes["/tool/axis"].points)
        assert np.allclose(axis[0], [tool.shaft_start, tool.shaft_end], atol=1e-4)
        assert np.allclose(axis[-1, 1], tool.tip, atol=1e-4)
        assert np.allclose(nodes["/target"].position, frame.target_in_eye * 1e3)
        # the forces: the true tip force at the tip, the sclera force at the trocar (1 mm/mN)
        forces = {"true": frame.tip_force_in_base, "sclera_force": frame.sclera_force_in_base,
                  "estimate": frame.tip_force_estimate_in_base}
        shown = [k for k in ("estimate", "true", "sclera_force")
                 if forces[k] is not None and np.linalg.norm(forces[k]) > 1e-6]
        assert view._forces_shown == tuple(shown) and nodes["/forces"].visible == bool(shown)
        for arrow, name in zip(np.asarray(nodes["/forces"].points), shown):
            origin = e.instrument_trocar if name == "sclera_force" else tool.tip
            assert np.allclose(arrow, [origin, origin + 1e3 * forces[name]], atol=1e-3)
        # known forces: 1 mN on the tip (a 1 mm arrow), 2 mN on the sclera, no estimate
        import dataclasses

        view.draw(dataclasses.replace(frame, tip_force_in_base=np.array([1e-3, 0, 0]),
                                      sclera_force_in_base=np.array([0, 2e-3, 0]),
                                      tip_force_estimate_in_base=None))
        assert view._forces_shown == ("true", "sclera_force")
        arrows = np.asarray(nodes["/forces"].points)
        assert np.allclose(arrows[0], [tool.tip, tool.tip + [1.0, 0, 0]], atol=1e-3)
        assert np.allclose(arrows[1], [e.instrument_trocar, e.instrument_trocar + [0, 2.0, 0]],
                           atol=1e-3)
        client = Client(view.port)
        wait_for(lambda: view.clients() == 1, what="the client")
        view.set_camera("microscope")
        camera = next(iter(view.server.get_clients().values())).camera
        assert np.allclose(camera.position, e.microscope_position)
        assert np.allclose(camera.look_at, 0.0) and np.allclose(camera.up_direction, (0, 1, 0))
        view.set_camera("orbit")
        assert np.allclose(camera.up_direction, (0, 0, 1))
        with pytest.raises(ValueError, match="preset"):
            view.set_camera("top")
    finally:
        if client is not None:
            client.close()
        view.stop()


@given(port=st.integers(0, 65535), host=st.sampled_from(["", "127.0.0.1", "0.0.0.0",
                                                          "localhost", "[::1]"]))
def test_addresses(port, host):
    text = f"{host}:{port}" if host else str(port)
    assert parse_address(text) == (host.strip("[]") or "127.0.0.1", port)


@pytest.mark.parametrize("text", ["", "abc", "65536", "-1", ":80", "host:", "1.2.3.4:x",
                                  "a b:80", "80.5"])
def test_bad_addresses_name_the_option(text):
    with pytest.raises(ValueError, match="--view"):
        parse_address(text)
