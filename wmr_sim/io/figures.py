"""Matplotlib figures of the paper's section 4 (PNG, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _titled(fig, axes, title: str, path: Path, which: str = "major") -> Path:
    """The stacked panels `axes` of `fig` finished as every run figure is (the title above, a legend and a grid in
    each panel), then saved."""
    axes[0].set_title(title)
    for ax in axes:
        ax.legend(loc="best", fontsize=7)
        ax.grid(alpha=0.3, which=which)
    return save(fig, path)


def save(fig, path: Path) -> Path:
    """Write a figure atomically (a temporary name, then renamed) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def _finish(fig, ax, path: Path, *, xlabel: str, ylabel: str, title: str) -> Path:
    """Labels, legend and grid of a time-series panel, then save it."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, path)


def velocity_figure(R_d: np.ndarray, R: np.ndarray, path: Path, *, title: str, channel: int = 0) -> Path:
    """Desired against actual velocity (Figs. 8a, 8b: v; 9a: v, 9b: ω) over the steps of a pattern."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    n = np.arange(1, len(R_d) + 1)
    ax.plot(n, R_d[:, channel], "-", color="k", lw=1.2, label="desired")
    ax.plot(n, R[:, channel], "--", color="tab:red", lw=1.0, label="actual")
    return _finish(fig, ax, path, xlabel="step i", ylabel=("v [m/s]", "ω [rad/s]")[channel], title=title)


def commands_figure(
    t: np.ndarray, actual: np.ndarray, desired: np.ndarray, path: Path, *, title: str, channel: int
) -> Path:
    """PNC command (actual) against the fuzzy controller's (desired) for the same inputs (Figs. 10a, 10b)."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, desired[:, channel], "-", color="k", lw=1.2, label="fuzzy (desired)")
    ax.plot(t, actual[:, channel], "--", color="tab:blue", lw=1.0, label="PNC (actual)")
    return _finish(fig, ax, path, xlabel="time [s]", ylabel=("v_d [m/s]", "ω_d [rad/s]")[channel], title=title)


def drive_figure(episodes: dict, reference: np.ndarray, path: Path, *, title: str) -> Path:
    """Driven paths of P (ground truth) against the reference path (Figs. 11, 12)."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(reference[:, 0], reference[:, 1], "-", color="k", lw=1.5, label="reference path")
    styles = [":", "--", "-.", "-"]
    for k, (name, ep) in enumerate(episodes.items()):
        ax.plot(ep.pose[:, 0], ep.pose[:, 1], styles[k % 4], lw=1.3, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, path, xlabel="x [m]", ylabel="y [m]", title=title)


def learning_curve(rms_v: list[float], rms_w: list[float], floor: tuple[float, float], path: Path) -> Path:
    """RMS tracking error per supervised-drive cycle, beside the one-step-lag floor."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    c = np.arange(1, len(rms_v) + 1)
    ax.semilogy(c, rms_v, label="RMS v [m/s]")
    ax.semilogy(c, rms_w, label="RMS ω [rad/s]")
    ax.axhline(floor[0], color="tab:blue", ls=":", lw=1, label="floor v")
    ax.axhline(floor[1], color="tab:orange", ls=":", lw=1, label="floor ω")
    ax.set_xlabel("cycle")
    ax.set_title("supervised drive (eq. 27): tracking error per cycle")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return save(fig, path)


def comparison_figure(rows: dict, metrics, path: Path, *, title: str, ylabel: str) -> Path:
    """Grouped bars: one group per controller, one bar per metric (log scale: errors span decades)."""
    names = list(rows)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.7 * len(names) + 2), 3.6))
    width = 0.8 / max(len(metrics), 1)
    x = np.arange(len(names))
    for i, m in enumerate(metrics):
        vals = np.array([rows[n].get(m, np.nan) for n in names], dtype=float)
        vals = np.where(np.isfinite(vals) & (vals > 0), vals, np.nan)
        ax.bar(x + (i - (len(metrics) - 1) / 2) * width, vals, width, label=m)
    ax.set_xticks(x, names, rotation=35, ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.set_title(f"comparison: {title}")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3, axis="y")
    return save(fig, path)


def learning_band(
    rms_v: dict[int, list[float]], rms_w: dict[int, list[float]], floor: tuple[float, float], path: Path
) -> Path:
    """Fig. 8's learning curve over seeds: the median per cycle, and the band between the lowest and highest seed."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for curves, label, color, fl in (
        (rms_v, "RMS v [m/s]", "tab:blue", floor[0]),
        (rms_w, "RMS ω [rad/s]", "tab:orange", floor[1]),
    ):
        n = min(len(c) for c in curves.values())
        a = np.array([c[:n] for c in curves.values()], dtype=float)
        c = np.arange(1, n + 1)
        ax.fill_between(c, a.min(axis=0), a.max(axis=0), color=color, alpha=0.25, lw=0)
        ax.plot(
            c, np.median(a, axis=0), color=color, lw=1.2, label=f"{label}, median of {len(a)} seeds (band: min–max)"
        )
        ax.axhline(fl, color=color, ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("cycle")
    ax.set_title("supervised drive (eq. 27) over seeds; dotted: the one-step-lag floors")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    return save(fig, path)


def seeds_drive_figure(
    drives: dict[str, dict[int, np.ndarray]], reference: np.ndarray, path: Path, *, title: str
) -> Path:
    """Every seed's driven path of P (ground-truth poses (N, 3)) for each named drive, against the reference."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(reference[:, 0], reference[:, 1], "-", color="k", lw=1.5, label="reference path")
    colors = ["tab:red", "tab:blue", "tab:green", "tab:purple"]
    for k, (name, by_seed) in enumerate(drives.items()):
        for j, (_seed, pose) in enumerate(sorted(by_seed.items())):
            if len(pose):
                ax.plot(
                    pose[:, 0],
                    pose[:, 1],
                    "-",
                    color=colors[k % 4],
                    lw=0.8,
                    alpha=0.6,
                    label=f"{name} ({len(by_seed)} seeds)" if j == 0 else None,
                )
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, path, xlabel="x [m]", ylabel="y [m]", title=title)


def _shade(ax, t: np.ndarray, unsettled: np.ndarray | None, label: str | None) -> None:
    """Grey bands over the steps where `unsettled` is True (the transients the settled RMS leaves out)."""
    if unsettled is None or not unsettled.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, unsettled.astype(np.int8), 0]))
    dt = t[1] - t[0] if len(t) > 1 else 1.0
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t[a], t[b - 1] + dt, color="0.85", lw=0, label=label if k == 0 else None)


def tracking_figure(
    t: np.ndarray,
    R_d: np.ndarray,
    R: np.ndarray,
    torque: np.ndarray,
    path: Path,
    *,
    title: str,
    unsettled: np.ndarray | None = None,
) -> Path:
    """A velocity episode over time: v and ω against the reference, the wheel torques; the steps the settled RMS
    leaves out (`unsettled`, the transients after each jump of the command) shaded grey."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.4), sharex=True)
    shaded = "left out of the settled RMS"
    for ch, (ax, unit) in enumerate(zip(axes[:2], ("v [m/s]", "ω [rad/s]"), strict=True)):
        _shade(ax, t, unsettled, shaded if ch == 0 else None)
        ax.plot(t, R_d[:, ch], "-", color="k", lw=1.2, label="reference")
        ax.plot(t, R[:, ch], "--", color="tab:red", lw=1.0, label="actual (truth)")
        ax.set_ylabel(unit)
    _shade(axes[2], t, unsettled, None)
    axes[2].plot(t, torque[:, 0], color="tab:blue", lw=0.9, label="τ left")
    axes[2].plot(t, torque[:, 1], color="tab:orange", lw=0.9, label="τ right")
    axes[2].set_ylabel("torque [N m]")
    axes[2].set_xlabel("time [s]")
    return _titled(fig, axes, title, path)


def overlay_velocity(traces: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], path: Path, *, title: str) -> Path:
    """Several velocity episodes over each other: label → (t, R_d, R); v above, ω below, each distinct reference
    in black."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.2), sharex=True)
    refs: list[np.ndarray] = []
    for t, R_d, _ in traces.values():
        if not any(r.shape == R_d.shape and np.array_equal(r, R_d) for r in refs):
            refs.append(R_d)
            for ch, ax in enumerate(axes):
                ax.plot(t, R_d[:, ch], "-", color="k", lw=1.3, label="reference" if len(refs) == 1 else None)
    for label, (t, _, R) in traces.items():
        for ch, ax in enumerate(axes):
            ax.plot(t, R[:, ch], lw=1.0, alpha=0.85, label=label)
    axes[0].set_ylabel("v [m/s]")
    axes[1].set_ylabel("ω [rad/s]")
    axes[1].set_xlabel("time [s]")
    return _titled(fig, axes, title, path)


def overlay_paths(drives: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, *, title: str) -> Path:
    """Several drives over each other: label → (reference path (M, 2), driven poses (N, ≥2)); each distinct
    reference in black."""
    fig, ax = plt.subplots(figsize=(6.5, 5))
    refs: list[np.ndarray] = []
    for ref, _ in drives.values():
        if not any(r.shape == ref.shape and np.array_equal(r, ref) for r in refs):
            refs.append(ref)
            ax.plot(ref[:, 0], ref[:, 1], "-", color="k", lw=1.5, label="reference path" if len(refs) == 1 else None)
    for label, (_, pose) in drives.items():
        ax.plot(pose[:, 0], pose[:, 1], lw=1.2, alpha=0.85, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, path, xlabel="x [m]", ylabel="y [m]", title=title)


def overlay_curves(curves: dict[str, tuple[list[float], list[float]]], path: Path, *, title: str) -> Path:
    """Several trainings' learning curves over each other: label → (RMS v per cycle, RMS ω per cycle)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.2), sharex=True)
    for label, (rv, rw) in curves.items():
        for ax, y in zip(axes, (rv, rw), strict=True):
            ax.semilogy(np.arange(1, len(y) + 1), y, lw=1.1, label=label)
    axes[0].set_ylabel("RMS v [m/s]")
    axes[1].set_ylabel("RMS ω [rad/s]")
    axes[1].set_xlabel("cycle")
    return _titled(fig, axes, title, path, which="both")
