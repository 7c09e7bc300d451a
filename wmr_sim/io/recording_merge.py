"""Several runs' recordings as one, for `wmr view RUN_A RUN_B ...`: each run's entities under a prefix of its own
(its run directory's name: ``<label>/velocity_test/...``), all in one recording on the shared timelines ``step``
and ``sim_time`` (every episode starts at step 0), so the runs overlay in one timeline and one 3D view.

The merged recording's layout: a first tab ``every run`` (the runs' worlds in one 3D view; v, ω and, for drives,
the cross-track of every run in one panel each, named and coloured by run), then each run's own tabs (as its
recording has them, under its prefix).
"""

from __future__ import annotations

import re
from pathlib import Path

from wmr_sim.io.recording import RECORDING_FILE, Recording, rr, rrb

MERGED_FILE = "view.rrd"
RUN_COLOURS = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (23, 190, 207)]
"""Each run's colour in the overlay panels, in the order the runs are named (then again from the first)."""
OVERLAY = {"v": "signals/velocity/v", "ω": "signals/velocity/w", "cross-track": "signals/path/cross_track"}
"""The overlay panels: name → each episode's entity in it."""


def run_labels(rrds: list[Path]) -> list[str]:
    """An entity-path-safe, distinct name per recording: its run directory's name (the file's stem for an .rrd
    of another name), other characters than letters, digits, ``-``, ``_`` and ``.`` made ``_``; a name met again
    gets ``_2``, ``_3``, ..."""
    labels: list[str] = []
    for rrd in rrds:
        rrd = Path(rrd).resolve()
        base = rrd.parent.name if rrd.name == RECORDING_FILE else rrd.stem
        base = re.sub(r"[^A-Za-z0-9_.-]", "_", base).strip(".") or "run"
        label, k = base, 1
        while label in labels:
            k += 1
            label = f"{base}_{k}"
        labels.append(label)
    return labels


def _episodes(paths: set[str]) -> dict[str, dict]:
    """The episodes among a recording's entity paths (``/<ep>/signals/velocity/v``): ep → its panels."""
    out = {}
    for p in sorted(paths):
        if p.endswith("/signals/velocity/v"):
            ep = p.removesuffix("/signals/velocity/v")
            out[ep] = {
                "drive": any(q.startswith(f"{ep}/signals/path/") for q in paths),
                "camera": f"{ep}/camera" in paths,
                "loop": any(q.startswith(f"{ep}/signals/loop/") for q in paths),
            }
    return out


def merge_recordings(rrds: list[Path], out_dir: Path, labels: list[str] | None = None) -> Path:
    """Write `rrds` as one recording ``out_dir/view.rrd``, each under its label (`run_labels`); its path."""
    import rerun.chunk as rrc

    labels = labels or run_labels(rrds)
    rec = Recording(out_dir, name="view", file_name=MERGED_FILE)
    overlay: dict[str, list[str]] = {name: [] for name in OVERLAY}
    worlds: list[str] = []
    with rec:
        for k, (rrd, label) in enumerate(zip(rrds, labels, strict=True)):
            chunks = [c for c in rrc.RrdReader(str(rrd)).stream().to_chunks() if not _is_property(c)]
            paths = {str(c.entity_path) for c in chunks}
            rec.rec.send_chunks([c.with_entity_path(f"/{label}{c.entity_path}") for c in chunks])
            for ep, panels in _episodes(paths).items():
                _add_episode(rec, f"{label}{ep}", panels)
                worlds.append(f"/{label}{ep}/world/**")
                for name, leaf in OVERLAY.items():
                    if f"{ep}/{leaf}" in paths:
                        entity = f"/{label}{ep}/{leaf}"
                        colour = RUN_COLOURS[k % len(RUN_COLOURS)]
                        rec.rec.log(entity, rr.SeriesLines(names=[f"{label}{ep} {name}"], colors=[colour]), static=True)
                        overlay[name].append(entity)
            if "/training/rms_v" in paths:
                rec._tabs.append((f"{label}/training", None))
        rec._first_tabs.append(_overlay_tab(worlds, overlay))
    return rec.path


def _add_episode(rec: Recording, prefix: str, panels: dict) -> None:
    """An episode's own tab in the merged recording, as its run's recording has it."""
    rec._tabs.append((prefix, panels["drive"]))
    if panels["camera"]:
        rec._cameras.add(prefix)
    if panels["loop"]:
        rec._loop_panels.add(prefix)


def _is_property(chunk) -> bool:
    """A recording's own properties (``/__properties``: its name, start time), not its data: the merged recording
    has its own."""
    return str(chunk.entity_path).startswith("/__")


def _overlay_tab(worlds: list[str], overlay: dict[str, list[str]]):
    panels = [
        rrb.TimeSeriesView(origin="/", contents=entities, name=f"{name} of every run")
        for name, entities in overlay.items()
        if entities
    ]
    view = rrb.Spatial3DView(origin="/", contents=worlds or ["/**"], name="every run")
    return rrb.Horizontal(view, rrb.Vertical(*panels), column_shares=[3, 2], name="every run")
