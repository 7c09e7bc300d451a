"""Run directories, atomic writes and checkpoints (docs/design.md §5).

A run directory holds `config.toml` (every resolved setting), `metrics.json`, `trajectories.npz` and
`checkpoint/`. Every file is written to a temporary name and renamed into place, so a crash or an
interrupt never leaves a half-written file where a finished one stood.

Checkpoints are `.npz` files loaded with ``allow_pickle=False`` (nothing loaded can execute code). They
carry a format version and the VNC settings they were trained with, as a JSON string.
"""

from __future__ import annotations

import json
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

try:
    import fcntl
except ImportError:  # Windows: no flock; a claim relies on the exclusive mkdir alone
    fcntl = None

CHECKPOINT_FORMAT = 1
CHECKPOINT_FILE = "vnc.npz"


class RunDirError(ValueError):
    """An output directory that cannot be used (exists and is not empty, or is a file)."""


class RunInUseError(RunDirError):
    """A run directory another wmr process is writing (a second `--resume` of one run, say)."""


MARKER = ".wmr-run"
"""The file that makes a directory one of ours: written when a run claims its directory (`prepare_out_dir`,
`default_out`), it is what a command checks before it clears a directory (`clear_own_dir`), and the process
writing the run holds a lock on it (`lock_run`), so that a second process cannot resume the run at the same time."""


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, of another format version or of another network shape."""


def default_out(command: str, root: str | Path = "runs") -> Path:
    """runs/<command>-<UTC timestamp>, e.g. runs/train-20261214T173000123456Z, claimed for this process (made
    empty, as `prepare_out_dir` claims). Two commands that get the same timestamp cannot get the same directory:
    the claim decides, and the loser takes the next of `-2`, `-3`, ..."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    base = Path(root) / f"{command}-{stamp}"
    for n in range(1, MAX_SUFFIX + 1):
        try:
            return _claim(base if n == 1 else base.with_name(f"{base.name}-{n}"), fresh=True)
        except RunDirError:
            continue
    raise RunDirError(f"{str(base)!r} and its suffixes -2 .. -{MAX_SUFFIX} are all taken; give --out")


def check_out_dir(path: str | Path) -> Path:
    """Refuse an existing non-empty directory (never overwrite a run) or a file; does not create it. A directory
    that holds nothing but the `MARKER` of a run that never wrote a file counts as empty."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise RunDirError(f"--out {str(p)!r} exists and is not a directory")
        if _holds_files(p):
            raise RunDirError(f"--out {str(p)!r} exists and is not empty; choose another directory")
    return p


def _holds_files(p: Path) -> bool:
    """Whether the directory `p` holds anything besides our `MARKER` (or the temporary file it is written to)."""
    try:
        return any(e.name != MARKER and not e.name.startswith(f".{MARKER}.") for e in os.scandir(p))
    except PermissionError:
        raise RunDirError(f"--out {str(p)!r} cannot be read: permission denied") from None


def is_ours(path: str | Path) -> bool:
    """Whether `path` is a directory a wmr run claimed (it holds the `MARKER`)."""
    return (Path(path) / MARKER).is_file()


def clear_own_dir(path: str | Path) -> None:
    """Remove the run directory `path` (an interrupted part of a study, to be made again): only one that is ours
    (`is_ours`); any other directory is refused, named, and left as it is."""
    import shutil

    p = Path(path)
    if not p.exists():
        return
    if not p.is_dir() or not (is_ours(p) or not _holds_files(p)):  # an empty one: stopped before its marker
        raise RunDirError(
            f"{str(p)!r} is not a directory a wmr run made (no {MARKER} in it), so it is not cleared: move it away "
            "or remove it yourself"
        )
    shutil.rmtree(p)


RUN_FILES = (
    "config.toml",
    "metrics.json",
    "trajectories.npz",
    "run.json",
    "errors.log",
    "checkpoint",
    "model_card.json",
    "model_files.json",
    "model",
    "figures",
)
"""What a run writes into its directory by name (``model_card.json``, ``model_files.json``, ``model``: its robot's
record, `wmr_sim.studies.model_record`; ``figures``: its pictures, `wmr_sim.studies.run_figures`; besides its
recordings, `recording*.rrd`, and their temporary files): all that `remove_run_files` removes."""


def remove_run_files(path: str | Path) -> list[str]:
    """Remove what a run wrote into its directory `path` (`RUN_FILES`, its recordings), for a run that starts over
    in place; anything else (a user's file) is left where it is. Only in a directory that is ours (`is_ours`).
    Returns the names removed."""
    import shutil

    p = Path(path)
    if not is_ours(p):
        raise RunDirError(f"{str(p)!r} is not a directory a wmr run made (no {MARKER} in it): nothing is removed")
    gone = []
    for e in p.iterdir():
        name = e.name
        recording = name.startswith("recording") and name.endswith(".rrd")
        if name in RUN_FILES or recording or (name.startswith(".recording.rrd.") and name.endswith(".tmp")):
            shutil.rmtree(e) if e.is_dir() and not e.is_symlink() else e.unlink()
            gone.append(name)
    return gone


_locks: dict[str, int] = {}
"""The run directories whose `MARKER` this process holds locked → the descriptor that holds the lock."""


def lock_run(path: str | Path) -> None:
    """Hold an exclusive lock on the run directory `path` for the rest of this process (on its `MARKER`, or on the
    directory itself where a run made before the marker has none); RunInUseError at once when another process
    holds it: two processes never write one run. Also refuses, named, a directory this process cannot write."""
    p = Path(path)
    key = str(p.resolve())
    if key in _locks:
        return
    if not os.access(p, os.W_OK | os.X_OK):
        raise RunDirError(f"{str(p)!r} cannot be written (permission denied): nothing was changed in it")
    target = p / MARKER
    try:
        fd = os.open(target if target.is_file() else p, os.O_RDONLY)
    except OSError as exc:
        raise RunDirError(f"{str(p)!r} cannot be opened: {exc.strerror}") from None
    if _lock(fd) is False:
        os.close(fd)
        raise RunInUseError(
            f"{str(p)!r} is in use by another wmr process (a run being written or resumed); wait for it to end"
        )
    _locks[key] = fd


def release_locks() -> None:
    """Let go of every run lock this process holds (`lock_run`): at the end of a command."""
    for key in list(_locks):
        os.close(_locks.pop(key))


def _write_marker(p: Path) -> None:
    """Write `MARKER` into the directory `p` just claimed, and hold its lock (`lock_run`)."""
    write_text(p / MARKER, json.dumps({"wmr": "run directory", "claimed": datetime.now(UTC).isoformat()}) + "\n")
    lock_run(p)


def prepare_out_dir(path: str | Path) -> Path:
    """Claim `path` for this run: make it (and its parents), or take it if it is an empty directory. Atomic: of
    several processes that claim one directory at the same moment, exactly one gets it and the others get
    RunDirError. A directory this process has claimed already (`default_out`) is returned as it is."""
    return _claim(check_out_dir(path))


MAX_SUFFIX = 1000
"""How many names (`-2`, `-3`, ...) `default_out` tries after its timestamp's own."""

_claims: dict[tuple[int, int], tuple[Path, int | None]] = {}
"""This process's claims: (st_dev, st_ino) of the directory → (its path, the descriptor that holds its lock, or
None once released). A lock is held while its directory is empty: that is what tells a second claimer that the
empty directory is taken; once the run has written a file there the directory speaks for itself."""


def claimed_by_this_process(path: str | Path) -> bool:
    """Whether `path` is the directory this process claimed (prepare_out_dir, default_out), not one that another
    run claimed at the same moment: only such a directory may be removed when the run fails before a result."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    return (st.st_dev, st.st_ino) in _claims


def _claimed_by_another(p: Path) -> RunDirError:
    return RunDirError(
        f"--out {str(p)!r} was claimed by another run started at the same time; choose another directory"
    )


def _claim(p: Path, *, fresh: bool = False) -> Path:
    """The one claim. Make sure `p` is a directory (os.mkdir: its parents as needed, the leaf exclusively; with
    `fresh`, only a directory this call makes will do), open it and take an exclusive, non-blocking flock on it
    (the directory holds no file of ours, so nothing in it needs cleaning up), then check that it is still the
    directory opened and that it is empty. The lock arbitrates whether this call made the directory or found
    it: a lock held by another process, or a directory no longer empty, means another run has it."""
    _release_settled()
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    if st is not None and (st.st_dev, st.st_ino) in _claims and not fresh:  # ours already (default_out)
        if _holds_files(p):
            raise RunDirError(f"--out {str(p)!r} exists and is not empty; choose another directory")
        return p
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file where a folder should be, a read-only parent, a full disk
        raise RunDirError(f"--out {str(p)!r} cannot be made: {exc.strerror or exc} ({exc.filename})") from None
    try:
        os.mkdir(p)
    except FileExistsError:
        if not p.is_dir():
            raise RunDirError(f"--out {str(p)!r} exists and is not a directory") from None
        if fresh or st is None:  # taken since we looked, by whoever made it
            raise _claimed_by_another(p) from None
    except OSError as exc:  # a read-only or missing parent, a full disk, a name too long
        raise RunDirError(f"--out {str(p)!r} cannot be made: {exc.strerror}") from None
    fd = _open_dir(p)
    try:
        locked = _lock(fd) if fd is not None else None
        if locked is False:
            raise _claimed_by_another(p)
        ours = os.fstat(fd) if fd is not None else os.stat(p)
        now = os.stat(p)
        if (now.st_dev, now.st_ino) != (ours.st_dev, ours.st_ino):  # removed and made again meanwhile
            raise _claimed_by_another(p)
        if _holds_files(p):  # empty when checked: another run has written there since
            raise _claimed_by_another(p)
        if not os.access(p, os.W_OK | os.X_OK):
            raise RunDirError(f"--out {str(p)!r} cannot be written (permission denied)")
    except BaseException:
        if fd is not None:
            os.close(fd)
        raise
    if not locked and fd is not None:  # no flock on this file system: only the exclusive mkdir arbitrated
        os.close(fd)
        fd = None
    _claims[(ours.st_dev, ours.st_ino)] = (p, fd)
    _write_marker(p)
    return p


def _open_dir(p: Path) -> int | None:
    """A descriptor of the directory `p` to lock, or None where there is no flock (Windows)."""
    if fcntl is None:
        return None
    try:
        return os.open(p, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except FileNotFoundError:  # removed since it was made or found
        raise _claimed_by_another(p) from None


def _lock(fd: int) -> bool | None:
    """Take an exclusive flock without waiting: True, False when another holds it, None when this file system
    has no flock on a directory (some network file systems)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError:
        return None
    return True


def _release_settled() -> None:
    """Let go of the locks no longer needed: a claimed directory that now holds a file is taken for good (every
    claimer refuses it), and one removed (or replaced) is no longer this process's."""
    for key, (p, fd) in list(_claims.items()):
        if fd is None:
            continue
        try:
            st = os.stat(p)
            gone = (st.st_dev, st.st_ino) != key
            settled = gone or _holds_files(p)
        except OSError:
            gone = settled = True
        if settled:
            os.close(fd)
            _claims[key] = (p, None)
        if gone:
            del _claims[key]


def _publish(tmp: str, path: Path) -> None:
    """Give a finished temporary file the usual permissions (mkstemp makes it 0600) and rename it into place."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def atomic_write(path: Path, write) -> None:
    """Call write(file) on a temporary file beside `path`, fsync, then rename it into place (or remove it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        _publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path: str | Path, text: str) -> None:
    data = text.encode("utf-8")
    atomic_write(Path(path), lambda fh: fh.write(data))


def write_json(path: str | Path, data: Any) -> None:
    write_text(path, json.dumps(data, indent=2, sort_keys=False, allow_nan=True) + "\n")


def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """np.savez to a temporary file, then rename: the previous file stays intact until the new one is whole."""
    atomic_write(Path(path), lambda fh: np.savez(fh, **arrays))


PNC_FILE = "pnc.npz"
"""The PNC's weights (a copy of the inverse velocity model's) beside the VNC's checkpoint."""


def save_checkpoint(
    run_dir: str | Path, state: dict[str, np.ndarray], meta: dict[str, Any], *, name: str = CHECKPOINT_FILE
) -> Path:
    """Write checkpoint/<name> (vnc.npz, or pnc.npz): the state arrays plus `__meta__` (JSON: format version,
    settings). The one writer of a checkpoint file."""
    meta = {"format": CHECKPOINT_FORMAT, **meta}
    arrays = dict(state)
    arrays["__meta__"] = np.array(json.dumps(meta))
    path = Path(run_dir) / "checkpoint" / name
    save_npz(path, arrays)
    return path


def load_checkpoint(
    run_dir: str | Path, *, name: str = CHECKPOINT_FILE
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a run directory's checkpoint/<name> (or a path to the .npz itself); refuses anything doubtful.
    The one loader of a checkpoint file."""
    p = Path(run_dir)
    path = p if p.suffix == ".npz" else p / "checkpoint" / name
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {str(path)!r} (expected RUN_DIR/checkpoint/{name})")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, EOFError...
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or truncated: {exc}") from None
    if "__meta__" not in arrays:
        raise CheckpointError(f"checkpoint {str(path)!r} has no metadata (not written by wmr?)")
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {str(path)!r} has unreadable metadata: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else meta
        raise CheckpointError(
            f"checkpoint {str(path)!r} has format version {got!r}; this wmr reads {CHECKPOINT_FORMAT}"
        )
    for k, a in arrays.items():  # a weight that is inf or NaN would act or learn nonsense without a word
        if a.dtype.kind not in "biufc":
            raise CheckpointError(f"checkpoint {str(path)!r}: array {k!r} holds {a.dtype} values, not numbers")
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            where = f" at index {tuple(int(i) for i in bad)}" if a.ndim else ""
            raise CheckpointError(
                f"checkpoint {str(path)!r}: array {k!r} holds a non-finite value{where} ({a[tuple(bad)]!r}); "
                "it cannot be used"
            )
    return arrays, meta


def checkpoint_meta(settings, cycles_done: int) -> dict:
    """What a VNC checkpoint records besides its arrays: the VNC settings, Δ, the cycles done, the seed."""
    return {
        "vnc": settings.vnc.to_dict(),
        "dt": settings.plant.dt,
        "cycles_done": cycles_done,
        "seed": settings.train.seed,
    }


def progress_arrays(rms_v, rms_w, kept: dict[str, np.ndarray], drives) -> dict[str, np.ndarray]:
    """What a resumed training run needs besides the weights: the per-cycle RMS, the kept trajectories and
    the (poses, commands) drives collected for the inverse model (no random numbers are drawn after the
    initial weights, so these make a resumed run bit-identical)."""
    out = {"progress.rms_v": np.array(rms_v, dtype=float), "progress.rms_w": np.array(rms_w, dtype=float)}
    out.update({f"kept.{k}": v for k, v in kept.items()})
    for i, (poses, commands) in enumerate(drives):
        out[f"drive{i}.poses"] = poses
        out[f"drive{i}.commands"] = commands
    return out


def restore_progress(arrays: dict[str, np.ndarray]):
    """`progress_arrays` read back from a checkpoint: (rms_v, rms_w, kept, drives)."""
    rms_v = [float(x) for x in arrays.get("progress.rms_v", [])]
    rms_w = [float(x) for x in arrays.get("progress.rms_w", [])]
    kept = {k[len("kept.") :]: v for k, v in arrays.items() if k.startswith("kept.")}
    drives = []
    i = 0
    while f"drive{i}.poses" in arrays:
        drives.append((arrays[f"drive{i}.poses"], arrays[f"drive{i}.commands"]))
        i += 1
    return rms_v, rms_w, kept, drives
