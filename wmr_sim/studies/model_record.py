"""What every run directory keeps of the robot it ran on (`record`), beside its config.toml:

- ``model_card.json``: the model card (`wmr_sim.plant.card`): the plant as MuJoCo computes it with the run's
  ``[plant]`` settings and mismatches applied, and the controllers' nominal parameters (``[model]``), keyed by
  Table 1's symbols: ``{"plant": {...}, "nominal": {...}}``, what ``wmr model-card --json`` prints;
- ``model_files.json``: every MJCF file the plant read (``[plant] model`` and its includes,
  `wmr_sim.plant.model_file.files_read`), each with its sha256 and where its copy is;
- ``model/``: a copy of each, in the layout of their folder (the main file's, or the folder holding all of them), so
  the copy's includes still resolve.

A run whose ``[plant] model`` has since gone (moved, deleted) is still a checkpoint: `fallback` finds the copy, and
``wmr velocity-test/drive --checkpoint RUN`` loads it with a one-line notice.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from wmr_sim.io import runs
from wmr_sim.settings import Settings

MODEL_CARD = "model_card.json"
MODEL_FILES = "model_files.json"
MODEL_DIR = "model"
RECORD_FILES = (MODEL_CARD, MODEL_FILES, MODEL_DIR)
"""What `record` writes into a run directory."""


def model_card(settings: Settings):
    """The model card of `settings`: (``{"plant": …, "nominal": …}``, the plant's `wmr_sim.plant.card.ModelCard`) — the
    plant `make_plant` builds on MuJoCo (its mismatches with it), at rest; the controllers' `Settings.model_params`."""
    from wmr_sim.catalogue.build import make_plant
    from wmr_sim.plant import card

    plant_card = card.card(plant=make_plant(settings, "mujoco"))
    return card.card_json(plant_card, settings.model_params()), plant_card


def record(out: str | Path, settings: Settings) -> None:
    """Write `out`'s ``model_card.json``, ``model_files.json`` and ``model/`` (module docstring)."""
    from wmr_sim.plant import model_file

    out = Path(out)
    card_json, _ = model_card(settings)
    runs.write_json(out / MODEL_CARD, card_json)
    files = model_file.files_read(settings.plant.model)
    root = Path(os.path.commonpath([str(p.parent) for p, _ in files]))
    entries = []
    for path, sha in files:
        rel = path.relative_to(root)
        data = path.read_bytes()
        runs.atomic_write(out / MODEL_DIR / rel, lambda fh, data=data: fh.write(data))
        entries.append({"path": str(path), "sha256": sha, "copy": (Path(MODEL_DIR) / rel).as_posix()})
    runs.write_json(out / MODEL_FILES, {"main": entries[0]["copy"], "files": entries})


def fallback(run_dir: str | Path, model: str) -> Path | None:
    """The copy in `run_dir` of its robot file `model` (``[plant] model``) when `model` is gone: ``model_files.json``'s
    main file, else ``RUN/model/<its name>``; None when there is none (or `model` is there, or is the shipped one)."""
    if not model or Path(model).expanduser().is_file():
        return None
    run_dir = Path(run_dir)
    try:
        main = json.loads((run_dir / MODEL_FILES).read_text())["main"]
        copy = run_dir / main
    except (OSError, ValueError, KeyError, TypeError):
        copy = run_dir / MODEL_DIR / Path(model).name
    return copy if copy.is_file() else None
