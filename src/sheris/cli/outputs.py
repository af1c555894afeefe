"""Output paths of the command line, checked before the work that fills them.

Every command that writes a file calls :func:`output_file` (or :func:`output_directory`) on
each output option first, so that a bad path fails in one line (``ValueError`` naming the
option and the path; exit code 2) before minutes of simulation, not after. The check is real:
the file is opened for appending (created and removed again if it did not exist), so a
missing directory, a read-only location or a path naming a directory all fail now.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

#: The path that stands for standard output where an option allows it.
STDOUT = "-"


def _reason(exc: OSError) -> str:
    return (exc.strerror or str(exc)).splitlines()[0]


def output_file(option: str, path, *, suffix: str | None = None,
                stdout: bool = False) -> Path | None:
    """The file ``path`` given to ``option``, checked writable now; None when not given (or
    ``"-"`` with ``stdout``: the caller writes to standard output).

    ``suffix`` (``".npz"``) is appended when the name lacks it, as the writer will do, so the
    check is on the file that will be written. ``ValueError`` (one line, naming the option and
    the path) if it cannot be written."""
    if path is None:
        return None
    text = str(path)
    if text == STDOUT:
        if stdout:
            return None
        raise ValueError(f"{option}: this command cannot write to standard output; give a file "
                         f"name (./- for a file named '-') (got {text!r})")
    if not text:
        raise ValueError(f"{option}: expected a file name (got {text!r})")
    path = Path(text)
    if suffix and path.suffix != suffix:
        path = path.with_name(path.name + suffix)
    existed = path.exists()
    try:
        with open(path, "ab"):  # appends nothing: an existing file is left as it is
            pass
    except OSError as exc:
        raise ValueError(f"{option}: cannot write: {_reason(exc)} (got {text!r})") from None
    if not existed:
        os.unlink(path)
    return path


def output_directory(option: str, path) -> Path | None:
    """The directory ``path`` given to ``option``, created now (with its parents) and checked
    writable; None when not given. ``ValueError`` (one line) if it cannot be."""
    if path is None:
        return None
    text = str(path)
    if not text:
        raise ValueError(f"{option}: expected a directory name (got {text!r})")
    path = Path(text)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ValueError(f"{option}: cannot create the directory (a file is in the way) "
                         f"(got {text!r})") from None
    except OSError as exc:
        raise ValueError(f"{option}: cannot create the directory ({_reason(exc)}) "
                         f"(got {text!r})") from None
    try:
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ValueError(f"{option}: cannot write into the directory ({_reason(exc)}) "
                         f"(got {text!r})") from None
    return path
