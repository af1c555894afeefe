"""The live view's tests need viser (they skip, saying so, without it) and one robot."""

from __future__ import annotations

import pytest

viser = pytest.importorskip("viser")


@pytest.fixture(scope="session")
def robot():
    from sheris import Robot

    return Robot.reference()


