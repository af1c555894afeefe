"""The cooperative mode in the simulation: the handle sensor, the eye's load, and the simulated
surgeon with and without the adaptive sclera-force term (the sclera force, the fixtures, the
tremor by an FFT of this test's own, a grating fault mid-run)."""

from __future__ import annotations

import base64
from html.parser import HTMLParser

import numpy as np
import pytest

from sheris.control.bodies import TOOL_FRAME
from sheris.control.cooperative import CooperativeConfig
from sheris.evaluation.cooperative import band_power, run_cooperative, summarise_cooperative
from sheris.evaluation.surgeon import SurgeonParams, tremor
from sheris.model.fields import ParameterError
from sheris.model.params import loads
from sheris.sim import SimOptions, Simulation
from sheris.sim.handle import HandleSensor, HandleSensorParams, from_robot_params
from sheris.trajectories import build


def test_handle_sensor_reads_the_wrench_in_its_frame_with_bias_and_noise(robot):
    q = np.array([0.001, -0.002, 0.003, 0.2, -0.1, 0.0, 0.0])
    p = HandleSensorParams(force_noise_std=0.01, torque_noise_std=1e-4,
                           force_bias=(0.1, -0.2, 0.3), torque_bias=(1e-3, 0.0, -2e-3))
    sensor = HandleSensor(robot, p, rng=np.random.default_rng(0))
    R = robot.link_frames(q)[TOOL_FRAME][:3, :3]
    f, tau = np.array([0.5, -0.25, 1.0]), np.array([0.01, 0.02, -0.03])
    readings = [sensor.read(0.0, q, f, tau) for _ in range(4000)]
    force = np.array([r.force_in_handle for r in readings])
    torque = np.array([r.torque_in_handle for r in readings])
    expected = np.array([R[:, k] @ f for k in range(3)]) + p.force_bias   # by columns of R
    assert force.mean(axis=0) == pytest.approx(expected, abs=4 * 0.01 / np.sqrt(4000))
    assert force.std(axis=0) == pytest.approx([0.01] * 3, rel=0.06)
    assert torque.mean(axis=0) == pytest.approx(R.T @ tau + p.torque_bias,
                                                abs=4 * 1e-4 / np.sqrt(4000))
    assert not readings[0].saturated
    assert sensor.read(0.0, q, [20.0, 0, 0], tau).saturated
    with pytest.raises(ValueError, match="hand wrench"):
        sensor.read(0.0, q, [np.nan, 0, 0], tau)


def test_the_parameter_file_section_is_validated_naming_the_field(reference_text):
    assert from_robot_params(loads(reference_text)).force_noise_std == pytest.approx(3.1e-3)
    bad = reference_text.replace("force_noise_std = 3.1e-3", "force_noise_std = -1.0")
    with pytest.raises(ParameterError, match=r"handle_sensor\.force_noise_std.*-1\.0"):
        from_robot_params(loads(bad))
    typo = reference_text.replace("torque_range = 0.12", "torque_rnage = 0.12")
    with pytest.raises(ParameterError, match=r"handle_sensor\.torque_range"):
        from_robot_params(loads(typo))


def test_push_eye_turns_the_eye_and_needs_it_free(robot):
    sim = Simulation(robot, SimOptions(eye_rotation=True, fbg_noise=False))
    trocar = robot.eye.instrument_trocar_in_base
    sim.push_eye([0.0, 0.1, 0.0], trocar)
    sim.run(0.3)
    torque = np.cross(np.asarray(trocar) - robot.eye.centre_in_base, [0.0, 0.1, 0.0])
    rotation = sim.state().eye_rotation
    # the shaft is outside the port at q = 0: the orbit's spring alone balances the push
    assert rotation == pytest.approx(torque / SimOptions().eye_stiffness, rel=0.02)
    with pytest.raises(ValueError, match="eye_rotation"):
        Simulation(robot, SimOptions()).push_eye([0.0, 0.1, 0.0], trocar)


def test_tremor_is_in_its_band_at_its_rms():
    x, xdot = tremor(4.0, 1e-3, 50e-6, np.random.default_rng(1))
    assert np.sqrt(np.mean(x ** 2, axis=0)) == pytest.approx([50e-6] * 3, rel=1e-9)
    spectrum = np.abs(np.fft.rfft(x, axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(x), 1e-3)
    inside = (freqs >= 8.0) & (freqs <= 12.0)
    assert spectrum[~inside].sum() < 1e-12 * spectrum[inside].sum()
    assert np.allclose(np.gradient(x, 1e-3, axis=0)[5:-5], xdot[5:-5], rtol=0,
                       atol=0.01 * np.abs(xdot).max())


def test_band_power_ratio_of_two_sines_is_their_amplitude_ratio_squared():
    t = np.arange(0, 4.0, 1e-3)[:, None]
    a = 1e-4 * np.sin(2 * np.pi * 10.0 * t) * np.ones((1, 3))
    b = 1e-5 * np.sin(2 * np.pi * 10.0 * t + 0.3) * np.ones((1, 3)) + 1e-3 * t  # plus a drift
    assert 10 * np.log10(band_power(a, 1e-3) / band_power(b, 1e-3)) == pytest.approx(20.0, abs=0.2)


def _own_band_db(hand, tip, dt=1e-3):
    """The band power ratio by one Hann-windowed FFT over the whole signal (not Welch)."""
    def power(x):
        x = (x - x.mean(axis=0)) * np.hanning(len(x))[:, None]
        s = np.abs(np.fft.rfft(x, axis=0)) ** 2
        f = np.fft.rfftfreq(len(x), dt)
        return s[(f >= 8.0) & (f <= 12.0)].sum()
    return 10 * np.log10(power(hand) / power(tip))


@pytest.fixture(scope="module")
def short_runs(robot):
    """Cannulation's first 3.5 s, the eye loaded from 0.3 s over 1.5 s: with the term, without
    it, and with a grating dying at 2.5 s."""
    traj = build(robot, "cannulation")
    surgeon = SurgeonParams(eye_push_start=0.3, eye_push_ramp=1.5, side_push_start=0.5)

    def dies(t, shifts):
        if t >= 2.5:
            shifts[4] = 0.0
        return shifts

    runs = {name: run_cooperative(robot, traj, adaptive=name != "off", surgeon=surgeon,
                                  duration=3.5, fault=dies if name == "fault" else None)
            for name in ("on", "off", "fault")}
    return runs


def test_adaptive_term_keeps_the_sclera_force_under_the_bound_without_it_exceeds(robot,
                                                                                short_runs):
    on = summarise_cooperative(robot, short_runs["on"])
    off = summarise_cooperative(robot, short_runs["off"])
    bound = CooperativeConfig().sclera_bound
    assert off.sclera_force_max > 1.15 * bound and off.time_above_bound > 0.1
    assert on.time_above_bound < 0.01 and on.sclera_force_max < 1.5 * bound
    for m in (on, off):
        assert m.violations_total == 0, m.violations
        assert m.rcm_max <= 50e-6
        assert m.tremor_attenuation_db >= 20.0
    # the pivot moved along the sclera force: the port's offset from the shaft shrank
    assert on.pivot_offset_max > 1e-4 and off.pivot_offset_max == 0.0
    assert on.port_offset_max < 0.7 * off.port_offset_max
    # the tip stayed where the surgeon held it: the same tracking with and without
    assert on.tip_rms == pytest.approx(off.tip_rms, rel=0.1)
    # the sideways push was held by the RCM and named
    assert on.resisting.get("rcm", 0) > 0.8 * len(short_runs["on"].t)


def test_tremor_attenuation_by_an_independent_fft(short_runs):
    run = short_runs["on"]
    deviation = run.tip_in_eye - run.intended_in_eye
    assert _own_band_db(run.tremor, deviation) >= 20.0


def test_a_grating_dying_mid_run_makes_the_term_hold_and_say_why(robot, short_runs):
    run = short_runs["fault"]
    after = run.t >= 2.5 + 0.05
    assert np.all(run.actions[after] == "hold")
    assert np.all(run.actions[run.t < 2.4][-100:] != "hold")
    held = run.pivot_offset[after]
    assert np.all(held == held[0])
    m = summarise_cooperative(robot, run)
    assert m.violations_total == 0 and m.refused_cycles > 0


class _Page(HTMLParser):
    """The report's tables (rows of (text, class) cells), images and headings."""

    def __init__(self):
        super().__init__()
        self.rows, self.images, self.headings, self._cell, self._where = [], [], [], None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = ["", None]
        elif tag == "span" and self._cell is not None:
            self._cell[1] = a.get("class")
        elif tag == "img":
            self.images.append(a)
        elif tag == "h2":
            self._where = "h2"
            self.headings.append("")

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.rows[-1].append(tuple(self._cell))
            self._cell = None
        elif tag == "h2":
            self._where = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[0] += data
        elif self._where == "h2":
            self.headings[-1] += data


def test_the_html_report_has_the_table_and_the_figures(robot, short_runs, tmp_path):
    """The report of the runs with and without the term: the table holds the metrics' rows
    (the targets marked), each figure a PNG; the figures' axes, bound, levels and band."""
    import matplotlib

    matplotlib.use("Agg")
    from sheris.evaluation.cooperative_report import (sclera_figure, tremor_figure,
                                                      write_cooperative_report)

    runs = [short_runs["on"], short_runs["off"]]
    metrics = [summarise_cooperative(robot, r) for r in runs]
    path = write_cooperative_report(tmp_path / "coop.html", runs, metrics, title="T")
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    head, *rows = page.rows
    assert [h for h, _ in head] == list(metrics[0].row())
    assert len(rows) == 2
    for row, m in zip(rows, metrics):
        cells = dict(zip((h for h, _ in head), row))
        assert cells["adaptive"][0] == ("on" if m.adaptive else "off")
        assert float(cells["sclera F max [mN]"][0]) == pytest.approx(m.sclera_force_max * 1e3,
                                                                     rel=2e-3)
        assert float(cells["tremor attenuation [dB]"][0]) == pytest.approx(
            m.tremor_attenuation_db, rel=2e-3)
        assert cells["violations"] == ("0", "pass")
    on, off = (dict(zip((h for h, _ in head), r)) for r in rows)
    assert on["above bound [%]"][1] == "pass" and off["above bound [%]"][1] == "pass"
    assert on["max / bound"][1] == "pass" and off["max / bound"][1] is None
    assert page.headings == ["Summary", "cannulation"]
    assert [i["alt"] for i in page.images] == ["sclera force against time", "tremor spectrum"]
    for img in page.images:
        png = base64.b64decode(img["src"].split(",", 1)[1])
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000

    c = runs[0].cooperative
    fig = sclera_figure(runs)
    force, cue = fig.axes[:2]
    assert force.get_ylabel() == "sclera force |F_s| [mN]" and cue.get_xlabel() == "time [s]"
    levels = sorted(float(line.get_ydata()[0]) for line in force.lines[2:])
    assert levels == pytest.approx([c.caution_fraction * c.sclera_bound * 1e3,
                                    c.warning_fraction * c.sclera_bound * 1e3,
                                    c.sclera_bound * 1e3])
    np.testing.assert_allclose(force.lines[0].get_ydata(),
                               np.linalg.norm(runs[0].sclera_force, axis=1) * 1e3)
    fig = tremor_figure(runs[0])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "frequency [Hz]" and "µm²/Hz" in ax.get_ylabel()
    span = ax.patches[0].get_extents().transformed(ax.transData.inverted())
    assert (span.x0, span.x1) == pytest.approx((8.0, 12.0))
    label = [t.get_text() for t in ax.get_legend().get_texts()][-1]
    assert f"{metrics[0].tremor_attenuation_db:.1f} dB" in label


def test_welch_spectrum_integrates_to_the_mean_square():
    """Parseval: a 10 Hz sine of amplitude A has mean square A^2 / 2, the integral of its
    density; white noise of std s, 3 s^2 over three axes, spread flat to the Nyquist rate."""
    from sheris.evaluation.cooperative import welch_spectrum

    dt = 1e-3
    t = np.arange(8000) * dt
    x = np.zeros((len(t), 3))
    x[:, 1] = 2e-6 * np.sin(2 * np.pi * 10.0 * t)
    f, density = welch_spectrum(x, dt)
    df = f[1] - f[0]
    assert density.sum() * df == pytest.approx(0.5 * (2e-6) ** 2, rel=0.01)
    assert f[np.argmax(density)] == pytest.approx(10.0)
    noise = np.random.default_rng(0).normal(0.0, 1e-6, (len(t), 3))
    _, density = welch_spectrum(noise, dt)
    assert density.sum() * df == pytest.approx(3e-12, rel=0.05)
    assert np.median(density[1:-1]) == pytest.approx(3e-12 / 500.0, rel=0.1)


@pytest.mark.parametrize("key, value, adaptive, mark", [
    ("above bound [%]", 0.5, "on", "pass"), ("above bound [%]", 2.0, "on", "fail"),
    ("above bound [%]", 75.5, "off", "pass"), ("above bound [%]", 0.0, "off", "fail"),
    ("max / bound", 1.5, "on", "pass"), ("max / bound", 1.6, "on", "fail"),
    ("max / bound", 1.6, "off", None), ("tremor attenuation [dB]", 19.9, "off", "fail"),
    ("RCM max [um]", 50.1, "on", "fail"), ("violations", 1, "off", "fail"),
    ("tip RMS [um]", 500.0, "on", None)])
def test_the_report_marks_each_target(key, value, adaptive, mark):
    from sheris.evaluation.cooperative_report import _cell

    cell = _cell(key, value, adaptive)
    assert (f'class="{mark}"' in cell) if mark else ("class" not in cell)
