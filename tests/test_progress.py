"""Progress on long work: a tqdm bar on a terminal, plain lines in logs, labelled lines for parallel workers."""

from __future__ import annotations

import io

from wmr_sim.io.progress import Progress, log


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_bar_that_ends_complete():
    out = _Terminal()
    p = Progress(40, stream=out)
    for k in range(1, 41):
        p.update(k, f"RMS v {0.1 / k:.4f} m/s")
    text = out.getvalue()
    assert "40/40" in text and "100%" in text and "RMS v 0.0025 m/s" in text and text.endswith("\n")


def test_logs_get_plain_lines_every_twentieth_and_workers_every_tenth_with_their_label():
    plain, labelled = io.StringIO(), _Terminal()  # a label wins over a terminal: several workers share it
    a, b = Progress(40, stream=plain), Progress(40, stream=labelled, label="seed 3")
    for k in range(1, 41):
        a.update(k, "x")
        b.update(k, "x")
    lines = plain.getvalue().splitlines()
    assert len(lines) == 20 and lines[0].startswith("2/40 x (") and lines[-1].startswith("40/40 x (")
    lab = labelled.getvalue().splitlines()
    assert len(lab) == 10 and all(ln.startswith("seed 3: ") for ln in lab) and "\r" not in labelled.getvalue()


def test_disabled_progress_and_log_write_nothing(capsys):
    out = _Terminal()
    p = Progress(10, stream=out, enabled=False)
    p.update(10, "x")
    log("compare", "quiet", False)
    assert out.getvalue() == "" and capsys.readouterr().err == ""
    log("compare", "hello")
    log("compare", "hello", "seed 2")
    assert capsys.readouterr().err.splitlines() == ["[compare] hello", "[seed 2] hello"]
