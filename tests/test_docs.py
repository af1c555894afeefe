"""Every snippet of README.md and docs/*.md runs, and shows what it prints.

Each ```python block runs in order in one namespace per file: a block with ``>>>`` prompts as a
doctest, its outputs compared number by number with a tolerance (and ``...`` for any text, as
doctest's ELLIPSIS; whitespace normalised), a plain block executed. The README's cheap shell
examples (``$ sheris ...``) run in a scratch directory, their shown output compared the same
way. The comparison is tested too (the last tests), so that a loose checker cannot hide a
stale doc.
"""

from __future__ import annotations

import contextlib
import doctest
import io
import math
import os
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)
NUMBER = r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
#: Two printed numbers agree within this relative tolerance, or this absolute one (values
#: printed at round-off level, such as residuals of 1e-10 m, agree with any other such value).
RTOL, ATOL = 2e-3, 1e-6
#: README shell commands cheap enough for the suite (a few seconds in all).
CHEAP = ("ik", "plan", "force", "urdf")


def blocks(path: Path):
    """(language, code, line number) of each fenced block of a markdown file."""
    text = path.read_text(encoding="utf-8")
    for m in FENCE.finditer(text):
        yield m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1


def matches(want: str, got: str) -> bool:
    """Whether ``got`` reads as ``want``: the same text, whitespace normalised, ``...`` for any
    text, each number of ``want`` within RTOL/ATOL of the one at its place in ``got``."""
    pattern, numbers = [], []
    for token in re.split(rf"(\.\.\.|{NUMBER}|\s+)", want.strip()):
        if not token:
            continue
        if token == "...":
            pattern.append(r".*?")
        elif token.isspace():
            pattern.append(r"\s*")
        elif re.fullmatch(NUMBER, token):
            pattern.append(rf"({NUMBER})")
            numbers.append(float(token))
        else:
            pattern.append(r"\s*".join(re.escape(c) for c in token.split()) or re.escape(token))
    m = re.fullmatch("".join(pattern), got.strip(), re.S)
    if m is None:
        return False
    return all(math.isclose(float(g), w, rel_tol=RTOL, abs_tol=ATOL)
               for g, w in zip(m.groups(), numbers))


class TolerantChecker(doctest.OutputChecker):
    def check_output(self, want, got, optionflags):
        return matches(want, got) or super().check_output(want, got, optionflags)


def run_python(path: Path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # snippets that write files write them here
    glob = {"__name__": f"docs_{path.stem}"}
    ran = 0
    for lang, code, line in blocks(path):
        if lang != "python":
            continue
        ran += 1
        if ">>>" in code:
            test = doctest.DocTestParser().get_doctest(code, glob, path.name, str(path), line)
            runner = doctest.DocTestRunner(checker=TolerantChecker(), optionflags=(
                doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE))
            out = io.StringIO()
            result = runner.run(test, out=out.write, clear_globs=False)
            assert result.failed == 0, f"{path.name}:{line}:\n{out.getvalue()}"
        else:
            try:
                exec(compile(code, f"{path.name}:{line}", "exec"), glob)
            except Exception as exc:  # noqa: BLE001: the report names the block
                raise AssertionError(f"{path.name}:{line}: {type(exc).__name__}: {exc}") from exc
    return ran


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_python_snippets_run(path, tmp_path, monkeypatch):
    run_python(path, tmp_path, monkeypatch)


def shell_examples(path: Path):
    """(argv, shown output, line) of each ``$ sheris ...`` line of the README's blocks."""
    for lang, code, line in blocks(path):
        if lang not in ("", "sh", "console"):
            continue
        lines = code.splitlines()
        for i, text in enumerate(lines):
            if not text.startswith("$ sheris "):
                continue
            out = []
            for nxt in lines[i + 1:]:
                if nxt.startswith("$ ") or not nxt.strip():
                    break
                out.append(nxt)
            argv = shlex.split(text[2:], comments=True)[1:]
            if "|" in argv:  # a pipeline: run its first command, its output is the pipe's
                argv = argv[:argv.index("|")]
                out = []
            yield argv, "\n".join(out), line + 1 + i


def test_readme_shell_examples(tmp_path, monkeypatch, capsys):
    from sheris.cli.main import main

    monkeypatch.chdir(tmp_path)
    ran = []
    for argv, shown, line in shell_examples(ROOT / "README.md"):
        if argv[0] not in CHEAP:
            continue
        capsys.readouterr()
        code = main(argv)
        got = capsys.readouterr().out
        assert code == 0, f"README.md:{line}: sheris {' '.join(argv)} exited {code}"
        if shown:
            assert matches(shown, got), (f"README.md:{line}: sheris {' '.join(argv)} printed\n"
                                         f"{got}\ninstead of\n{shown}")
        ran.append(argv[0])
    assert {"ik", "plan", "force"} <= set(ran)  # the examples are still there and ran
    # every file an example reads was written by an earlier one
    assert all(os.path.exists(f) for f in ("rig.csv", "cal.json", "forces.csv"))


# ---- the checker itself ------------------------------------------------------------------
@pytest.mark.parametrize("want, got, ok", [
    ("('converged', 3, 5.8e-10)", "('converged', 3, 5.786e-10)", True),
    ("(array([ 0.0158,  0.3657]), 8.7e-19)", "(array([0.01580061, 0.36571]), 3.2e-18)", True),
    ("a 0.534 s", "a 0.9 s", False),                  # numbers are compared
    ("a ... s, 4 waypoints", "a 0.9 s, 4 waypoints", True),
    ("a ... s, 4 waypoints", "a 0.9 s, 5 waypoints", False),
    ("converged after 3", "converged after 4", False),
    ("tried linear", "tried roadmap", False),         # text is compared
    ("x  y\n z", "x y z", True),                      # whitespace is not
    ("1.5 mm", "1.5 mm extra", False),
])
def test_tolerant_comparison(want, got, ok):
    assert matches(want, got) is ok


def test_a_stale_doctest_fails(tmp_path, monkeypatch):
    doc = tmp_path / "stale.md"
    doc.write_text("```python\n>>> 1 + 1\n3\n```\n", encoding="utf-8")
    with pytest.raises(AssertionError, match="stale.md"):
        run_python(doc, tmp_path, monkeypatch)
    doc.write_text("```python\nundefined_name\n```\n", encoding="utf-8")
    with pytest.raises(AssertionError, match="NameError"):
        run_python(doc, tmp_path, monkeypatch)
    doc.write_text("```python\n>>> 0.1 + 0.2\n0.3\n```\n", encoding="utf-8")
    assert run_python(doc, tmp_path, monkeypatch) == 1
