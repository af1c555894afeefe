"""Long commands (``sim``, ``evaluate``, ``teleop``): progress, bounded memory, Ctrl-C.

A recording is kept in memory until it is saved, so a command refuses up front a duration
whose recording would not fit in the memory available now (:func:`check_recording_fits`,
naming the estimated size) instead of growing to gigabytes and failing late. Progress is shown
with rich on standard error (standard output stays for the result, JSON included), only on a
terminal. Ctrl-C is caught by the command, which prints what it did and returns
:data:`~sheris.cli.main.INTERRUPTED`.
"""

from __future__ import annotations

import os

from rich.console import Console
from rich.progress import (BarColumn, Progress, TextColumn, TimeElapsedColumn,
                           TimeRemainingColumn)

#: Peak bytes of memory per recorded sample, from the simulation's log to the saved file: at
#: the end of a run the log's rows (57 float64, 456 B) and their concatenation coexist, then the
#: concatenation and the recording's read-only channels; the command's summary arrays come on
#: top. Measured with tracemalloc on ``sheris sim --record`` runs of two durations (the
#: slope, so the fixed cost of the imports and the model drops out): 0.91 kB a sample
#: (tests/cli/test_long_runs.py checks that the measure stays below this bound and near it).
RECORDING_BYTES_PER_SAMPLE = 1200
#: Fraction of the available memory a recording may take.
MEMORY_FRACTION = 0.5


def available_memory() -> int | None:
    """Bytes of memory available now (``MemAvailable`` of ``/proc/meminfo``, else the free
    physical pages); None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000.0 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def recording_bytes(duration: float, sample_rate: float) -> float:
    """Estimated peak memory (bytes) of recording ``duration`` s at ``sample_rate`` Hz."""
    return (duration * sample_rate + 1.0) * RECORDING_BYTES_PER_SAMPLE


def check_recording_fits(option: str, duration: float, sample_rate: float,
                         available: int | None = None) -> None:
    """``ValueError`` naming ``option`` if a recording of ``duration`` s at ``sample_rate`` Hz
    would take more than :data:`MEMORY_FRACTION` of the available memory (``available``
    bytes; default: :func:`available_memory`), with the estimate and the longest duration
    that fits."""
    available = available_memory() if available is None else available
    if available is None:
        return
    need = recording_bytes(duration, sample_rate)
    budget = MEMORY_FRACTION * available
    if need > budget:
        longest = max(0.0, budget / RECORDING_BYTES_PER_SAMPLE - 1.0) / sample_rate
        raise ValueError(
            f"{option}: the recording of {duration:.6g} s ({duration * sample_rate:.3g} samples "
            f"at {sample_rate:.6g} Hz) would need about {_size(need)} of memory, more than "
            f"{MEMORY_FRACTION:.0%} of the {_size(available)} available: give at most "
            f"{longest:.4g} s (got {duration!r})")


def progress_console() -> Console:
    """The console progress goes to: standard error."""
    return Console(stderr=True, highlight=False)


def progress_bar(console: Console | None = None) -> Progress:
    """A progress display (transient: it leaves the terminal as it was), shown only on a
    terminal."""
    console = progress_console() if console is None else console
    return Progress(TextColumn("{task.description}"), BarColumn(),
                    TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                    TextColumn("left"), TimeRemainingColumn(), console=console,
                    transient=True, disable=not console.is_terminal)
