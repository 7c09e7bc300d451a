"""The documented examples run as written, so they cannot drift from the code: every ```python block of
docs/guide.md and the example of `wmr_sim.api`'s docstring, each in a fresh namespace, in a folder that holds
examples/my_controllers.py (as the guide's "from examples/") and ``RUN``, a short `wmr velocity-test` run (what the
recipes' ``RUN`` stands for). A block that cannot run in a test is marked ``<!-- no-test: why -->`` just before it.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc

import wmr_sim.api
from wmr_sim.cli.main import main

REPO = Path(__file__).resolve().parent.parent
GUIDE = REPO / "docs" / "guide.md"
NO_TEST = re.compile(r"<!--\s*no-test:\s*(.*?)\s*-->\s*\Z")
MAX_EXCUSED = 1
"""How many of the guide's Python blocks may be excused from running."""


def python_blocks(text: str) -> list[tuple[int, str, str | None]]:
    """Each ```python block of Markdown `text`: (its first line, its code, the reason of a ``<!-- no-test: reason
    -->`` just before it, or None)."""
    out = []
    for m in re.finditer(r"^```python\n(.*?)^```", text, re.S | re.M):
        before = text[: m.start()]
        excused = NO_TEST.search(before.rstrip())
        out.append((before.count("\n") + 1, m.group(1), excused.group(1) if excused else None))
    return out


def docstring_example(doc: str) -> str:
    """The first block of lines indented by four spaces in a docstring, dedented (its example)."""
    m = re.search(r"(?:^    \S.*\n|^\s*\n)+", doc, re.M)
    assert m, "the docstring has no indented example"
    return textwrap.dedent(m.group(0)).strip() + "\n"


BLOCKS = python_blocks(GUIDE.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder like a user's: examples/my_controllers.py, and RUN, a `wmr velocity-test` run of 50 steps."""
    d = tmp_path_factory.mktemp("docs")
    shutil.copy(REPO / "examples" / "my_controllers.py", d)
    (d / "short.csv").write_text("t,v_d,w_d\n0,0.3,0.1\n0.5,0.5,-0.2\n1.0,0.4,0\n")
    assert main(["velocity-test", "--loop", "lqr", "--pattern", str(d / "short.csv"), "--out", str(d / "RUN")]) == 0
    return d


def _run(code: str, where: Path, monkeypatch) -> tuple[dict, str]:
    """`code` run as a script in `where`: its namespace and what it printed."""
    monkeypatch.chdir(where)
    namespace = {"__name__": "__doc_example__"}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "<doc example>", "exec"), namespace)
    return namespace, out.getvalue()


def _check(code: str, namespace: dict, where: Path) -> None:
    """What a block says it does, done: each recording it writes opens, and a recording read back holds the run's
    steps."""
    for name in re.findall(r"wmr\.record\(\"([^\"]+)\"", code):
        assert rrc.RrdReader(str(where / name)).recordings(), name
    if "RrdReader(" in code:
        steps = len(np.load(where / "RUN" / "trajectories.npz")["R_d"])
        v = namespace["v"]
        assert sorted(v) == list(range(steps)) and all(math.isfinite(x) for x in v.values())


def test_the_guide_has_python_examples_and_few_are_excused():
    assert len(BLOCKS) >= 3
    excused = [(line, why) for line, _, why in BLOCKS if why is not None]
    assert len(excused) <= MAX_EXCUSED and all(why for _, why in excused), excused


@pytest.mark.parametrize("line, code, why", BLOCKS, ids=[f"guide.md:{b[0]}" for b in BLOCKS])
def test_a_python_block_of_the_guide_runs_as_written(line, code, why, folder, monkeypatch):
    if why is not None:
        pytest.skip(f"docs/guide.md:{line} is marked no-test: {why}")
    namespace, _ = _run(code, folder, monkeypatch)
    _check(code, namespace, folder)


def test_the_example_of_the_api_docstring_runs_as_written(folder, monkeypatch):
    code = docstring_example(wmr_sim.api.__doc__)
    assert "wmr.drive(" in code and "ep_d, ref, row_d = " in code  # drive returns three values
    namespace, _ = _run(code, folder, monkeypatch)
    _check(code, namespace, folder)
    assert math.isfinite(namespace["row"]["rms_v"]) and namespace["row_d"]["reached_end"]


def test_the_extractors_find_blocks_their_reasons_and_the_docstring_example():
    text = "a\n```python\nx = 1\n```\n<!-- no-test: needs a server -->\n```python\ny = 2\n```\n```toml\nz = 3\n```\n"
    assert python_blocks(text) == [(2, "x = 1\n", None), (6, "y = 2\n", "needs a server")]
    assert docstring_example("Title.\n\n    a = 1\n\n    b = 2\nText.\n") == "a = 1\n\nb = 2\n"


def test_the_guides_numbers_are_the_codes():
    """The limits the guide states are the constants the code checks against."""
    from wmr_sim.tasks import commands, paths

    text = " ".join(GUIDE.read_text(encoding="utf-8").split())
    assert f"|v_d| ≤ {commands.V_MAX:.1f} m/s and |ω_d| ≤ {commands.W_MAX:.1f} rad/s" in text
    assert f"at most {commands.MAX_STEPS:,} steps".replace(",", " ") in text
    assert f"dx and dy within ±{paths.MAX_COORD / 1000:g} km" in text
