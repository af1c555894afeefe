"""Helpers of the tests that read modified parameter files: the test data directory, the
parameter file with replaced joint origins, random origin offsets. A module of its own, not
conftest (``from conftest import`` found tests/view's conftest when both ran in one session)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"


def with_origins(text: str, origins: list[tuple[list[float], list[float]]]) -> str:
    """The parameter file text with the i-th inline ``origin``/``mount`` table (SHER's 5 joints,
    then the tool mount, in file order) replaced by ``origins[i] = (xyz, rpy)``."""
    pattern = re.compile(r"^(origin|mount) = \{ xyz = \[[^\]]*\], rpy = \[[^\]]*\] \}", re.M)
    matches = list(pattern.finditer(text))
    assert len(matches) == len(origins), "the parameter file layout changed"
    out, last = [], 0
    for m, (xyz, rpy) in zip(matches, origins):
        out.append(text[last:m.start()])
        out.append(f"{m.group(1)} = {{ xyz = {list(map(float, xyz))}, "
                   f"rpy = {list(map(float, rpy))} }}")
        last = m.end()
    return "".join(out) + text[last:]


def random_offsets(rng: np.random.Generator, mount_rpy=(np.pi, 0.0, 0.0)):
    """Random joint origins for SHER's 5 joints and the mount: offsets of a few mm and up to
    0.15 rad, the size of real assembly and calibration offsets (and larger than most)."""
    origins = [(rng.uniform(-0.005, 0.005, 3), rng.uniform(-0.15, 0.15, 3)) for _ in range(5)]
    origins.append((rng.uniform(-0.005, 0.005, 3),
                    np.asarray(mount_rpy) + rng.uniform(-0.15, 0.15, 3)))
    return origins
