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
    """Progress of a long loop on stderr: a tqdm bar (the cycle, its RMS errors, elapsed time, ETA) when stderr
    is a terminal; otherwise plain lines every twentieth of the way (logs, CI).

    With a `label` (several processes sharing one terminal, e.g. a sweep's or the seeds' trainings): plain
    lines that start with the label, every tenth of the way.
    """

    def __init__(self, total: int, *, stream=None, enabled: bool = True, label: str = "") -> None:
        self.total, self.stream, self.enabled, self.label = total, stream or sys.stderr, enabled, label
        self.t0 = time.perf_counter()
        self.tty = not label and bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = max(1, total // (10 if label else 20))
        self._bar = None
        if enabled and self.tty:
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=self.stream, unit="cycle", dynamic_ncols=True)

    def update(self, k: int, text: str) -> None:
        """Cycle `k` of `total` is done; `text` says how it went."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.n = k
            self._bar.set_postfix_str(text, refresh=False)
            self._bar.refresh()
            if k >= self.total:
                self._bar.close()
            return
        if k % self.every and k != self.total:
            return
        el = time.perf_counter() - self.t0
        eta = el / k * (self.total - k)
        line = f"{k}/{self.total} {text} ({el:.0f} s elapsed, ~{eta:.0f} s left)"
        self.stream.write((f"{self.label}: " if self.label else "") + line + "\n")
        self.stream.flush()
