"""Progress on long work: labelled lines and a progress bar on stderr."""

from __future__ import annotations

import sys
import time


def log(label: str, msg: str, enabled: bool | str = True) -> None:
    """A line ``[label] msg`` on stderr; `enabled` False silences it, a string replaces the label (one seed's
    worker among several sharing a terminal)."""
    if enabled:
        label = enabled if isinstance(enabled, str) else label
        print(f"[{label}] {msg}", file=sys.stderr, flush=True)


class Progress:
    """One line on stderr: the cycle, its RMS errors, elapsed time and ETA (a bar when stderr is a tty).

    With a `label` (several processes sharing one terminal, e.g. a sweep's trainings): plain lines that
    start with the label, every tenth of the way.
    """

    def __init__(self, total: int, *, stream=None, enabled: bool = True, label: str = "") -> None:
        self.total, self.stream, self.enabled, self.label = total, stream or sys.stderr, enabled, label
        self.t0 = time.perf_counter()
        self.tty = not label and bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = 1 if self.tty else max(1, total // (10 if label else 20))

    def update(self, k: int, text: str) -> None:
        if not self.enabled or (k % self.every and k != self.total):
            return
        el = time.perf_counter() - self.t0
        eta = el / k * (self.total - k)
        width = 24
        fill = int(width * k / self.total)
        bar = "#" * fill + "-" * (width - fill)
        line = f"[{bar}] {k}/{self.total} {text} {el:.0f}s elapsed, ~{eta:.0f}s left"
        if self.label:
            line = f"{self.label}: {k}/{self.total} {text} ({el:.0f} s elapsed, ~{eta:.0f} s left)"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if k == self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
