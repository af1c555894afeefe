"""Damaged run files: each is "not a readable run file: <why>", exit 2, one line; loading
never unpickles; a seeded fuzz of byte corruption and truncation of a real run file never
gives a traceback."""

from __future__ import annotations

import pickle
import zipfile

import numpy as np
import pytest

from sheris.cli.main import main
from sheris.evaluation import EvaluationRun
from sheris.sim import Recording
from sheris.sim.recording import UnreadableFile

from control.short_run import short_run as _short_run

PREFIX = "not a readable run file: "
FUZZ_CASES = 240


@pytest.fixture(scope="module")
def run_file(robot, tmp_path_factory):
    """A real run file: the short run of the evaluation tests, simulated and saved."""
    return _short_run(robot)[1].save(tmp_path_factory.mktemp("run") / "short.npz")


def _refused(path, why: str) -> str:
    with pytest.raises(UnreadableFile) as err:
        EvaluationRun.load(path)
    message = str(err.value)
    assert message.startswith(PREFIX) and why in message, message
    assert message.endswith(f"(got {str(path)!r})") and "\n" not in message
    return message


@pytest.mark.parametrize("name, content, why", [
    ("empty.npz", b"", "the file is empty"),
    ("text.npz", b"time,x\n0,1\n", "not an .npz (zip) file"),
    ("text.csv", "a text file, é\n".encode(), "not an .npz (zip) file"),
    ("zip-ish.npz", b"PK\x03\x04" + b"\x00" * 10, "truncated or damaged"),
])
def test_files_that_are_not_npz(tmp_path, name, content, why, capsys):
    path = tmp_path / name
    path.write_bytes(content)
    _refused(path, why)
    assert main(["report", str(path), "--no-report"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sheris report: error: {PREFIX}") and err.count("\n") == 1, err
    assert "allow_pickle" not in err and "Traceback" not in err


def test_truncated_and_bad_crc(run_file, tmp_path):
    data = run_file.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[:len(data) // 2])
    _refused(cut, "truncated or damaged (BadZipFile")
    # flip one byte inside the first member's compressed data: the CRC (or zlib) fails
    with zipfile.ZipFile(run_file) as z:
        info = z.infolist()[0]
    offset = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 20
    flipped = bytearray(data)
    flipped[offset] ^= 0xFF
    bad = tmp_path / "crc.npz"
    bad.write_bytes(bytes(flipped))
    message = _refused(bad, "truncated or damaged")
    assert "CRC" in message or "zlib" in message or "error" in message, message
    missing = tmp_path / "missing.npz"
    _refused(missing, "cannot open: No such file or directory")


def test_wrong_kinds_of_npz(run_file, tmp_path):
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    _refused(other, "format: expected 'sheris.recording/1' (got '')")
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    _refused(single, "a single .npy array")
    # a plain recording is a sheris file, but not a run
    recording = Recording.load(run_file)
    plain = Recording(**{k: getattr(recording, k) for k in ("t", "q", "qd", "q_cmd",
                                                            "tip_pose", "rcm_error",
                                                            "tip_force_in_base",
                                                            "sclera_force_in_base", "fbg",
                                                            "eye_rotation")},
                      meta={k: v for k, v in recording.meta.items() if k != "evaluation"}
                      ).save(tmp_path / "plain")
    _refused(plain, "evaluation: missing from the recording's meta")


class _Trap:
    """Unpickling this creates ``marker``: proof that a loader unpickled."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_loading_never_unpickles(run_file, tmp_path):
    marker = tmp_path / "unpickled"
    with np.load(run_file, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    trap = np.empty(1, dtype=object)
    trap[0] = _Trap(marker)
    for key in ("meta", "extra/trap", "q"):  # as the meta, an unknown extra, a channel
        path = tmp_path / f"pickled-{key.replace('/', '_')}.npz"
        np.savez(path, **{**arrays, key: trap})
        _refused(path, "holds pickled (object) data, which sheris never loads")
        with pytest.raises(UnreadableFile, match="not a readable recording: holds pickled"):
            Recording.load(path)
    assert not marker.exists()
    # and a pickle file renamed .npz is not a zip: refused before numpy sees it
    pickled = tmp_path / "pickle.npz"
    pickled.write_bytes(pickle.dumps(_Trap(marker)))
    _refused(pickled, "not an .npz (zip) file")
    assert not marker.exists()


def _corrupt(data: bytes, rng: np.random.Generator) -> bytes:
    """One seeded corruption: truncation, flipped bytes, a zeroed run, a random overwrite of
    the zip's central directory, or junk appended."""
    kind = rng.integers(5)
    b = bytearray(data)
    if kind == 0:
        return bytes(b[:rng.integers(0, len(b))])
    if kind == 1:
        for i in rng.integers(0, len(b), rng.integers(1, 9)):
            b[i] ^= int(rng.integers(1, 256))
        return bytes(b)
    if kind == 2:
        i = int(rng.integers(0, len(b)))
        n = min(len(b) - i, int(rng.integers(1, 200)))
        b[i:i + n] = bytes(n)
        return bytes(b)
    if kind == 3:  # the tail holds the central directory and the end record
        i = int(rng.integers(max(0, len(b) - 2000), len(b)))
        b[i] = int(rng.integers(0, 256))
        return bytes(b)
    return bytes(b) + rng.bytes(int(rng.integers(1, 64)))


def test_fuzzed_run_files_never_give_a_traceback(run_file, tmp_path, capsys):
    data = run_file.read_bytes()
    rng = np.random.default_rng(20261217)
    path = tmp_path / "fuzzed.npz"
    outcomes = {"loaded": 0, "refused": 0}
    cli_checked = 0
    for case in range(FUZZ_CASES):
        path.write_bytes(_corrupt(data, rng))
        try:
            EvaluationRun.load(path)
        except UnreadableFile as exc:
            message = str(exc)
            assert message.startswith(PREFIX) and "\n" not in message, (case, message)
            outcomes["refused"] += 1
            if cli_checked < 25:  # the command line: one line, exit 2
                cli_checked += 1
                assert main(["report", str(path), "--no-report"]) == 2, case
                err = capsys.readouterr().err
                assert err.startswith(f"sheris report: error: {PREFIX}"), (case, err)
                assert err.count("\n") == 1, (case, err)
        else:
            outcomes["loaded"] += 1  # a byte no reader checks (a timestamp, junk after the end)
    assert outcomes["refused"] > FUZZ_CASES // 2, outcomes


def test_fuzzed_plain_recordings(run_file, tmp_path):
    """The same corruptions through ``Recording.load``: always ``UnreadableFile``."""
    data = run_file.read_bytes()
    rng = np.random.default_rng(7)
    path = tmp_path / "fuzzed.npz"
    for case in range(60):
        path.write_bytes(_corrupt(data, rng))
        try:
            Recording.load(path)
        except UnreadableFile as exc:
            assert str(exc).startswith("not a readable recording: "), (case, str(exc))


def test_a_good_file_still_loads(run_file):
    run = EvaluationRun.load(run_file)
    assert len(run.recording) > 2 and run.trajectory.name == "short"
