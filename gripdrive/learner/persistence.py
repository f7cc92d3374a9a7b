"""Saving and loading an agent: one ``.npz`` file, no pickle, atomic writes.

The file holds numpy arrays (weights, traces, the tile table) and a JSON header stored as a uint8 array:
format name, schema version, the agent's config, its rng state and episode counters, and a SHA-256 over
every array's dtype, shape and bytes. Loading checks all of it and raises :class:`LearnerFileError` with a
one-line reason. Writing goes to a temporary file in the same directory, is fsynced, then renamed over
the target, so a crash at any point leaves either the old file or the new one, never a torn one.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .base import Learner

FORMAT = "gripdrive.learner"
SCHEMA_VERSION = 1


class LearnerFileError(Exception):
    """A learner file is missing, truncated, corrupt, of another schema or of another configuration."""


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def dumps_header(learner: Learner, arrays: dict[str, np.ndarray]) -> bytes:
    header = {
        "format": FORMAT,
        "schema": SCHEMA_VERSION,
        "kind": learner.kind,
        "config": learner.config.to_dict(),
        **learner.state_header(),
        "sha256": _digest(arrays),
    }
    return json.dumps(header, sort_keys=True).encode()


def save(learner: Learner, path: str | os.PathLike[str]) -> Path:
    """Write ``learner`` to ``path`` atomically; returns the path."""
    target = Path(path)
    arrays = learner.state_arrays()
    header = np.frombuffer(dumps_header(learner, arrays), dtype=np.uint8)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, header=header, **arrays)  # type: ignore[arg-type]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    return target


def remove_stale_temps(path: str | os.PathLike[str]) -> int:
    """Remove what ``save`` left of ``path`` when it was killed mid-write (``.NAME.*.tmp`` beside it); returns
    how many. Call before a run that saves there starts (no save of it is in progress then)."""
    target = Path(path)
    removed = 0
    for stale in target.parent.glob(f".{target.name}.*.tmp"):
        stale.unlink(missing_ok=True)
        removed += 1
    return removed


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on directories; the rename is still atomic
    finally:
        os.close(fd)


def load(path: str | os.PathLike[str], expect: Any | None = None) -> Any:
    """Read a learner of whichever kind the file holds; with ``expect`` (a config), refuse a file of another
    kind or configuration (the seed aside). Raises LearnerFileError with a one-line reason."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except FileNotFoundError:
        raise LearnerFileError(f"{p}: no such file") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise LearnerFileError(f"{p}: not a readable learner file (truncated or corrupt: {e})") from None
    if "header" not in arrays:
        raise LearnerFileError(f"{p}: no header; not a gripdrive learner file")
    try:
        header: Any = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LearnerFileError(f"{p}: header is corrupt ({e})") from None
    if not isinstance(header, dict):
        raise LearnerFileError(f"{p}: header is not a JSON object")
    if header.get("format") != FORMAT:
        raise LearnerFileError(f"{p}: format {header.get('format')!r}, expected {FORMAT!r}")
    if header.get("schema") != SCHEMA_VERSION:
        raise LearnerFileError(f"{p}: schema version {header.get('schema')}, this gripdrive reads "
                               f"{SCHEMA_VERSION}")
    if _digest(arrays) != header.get("sha256"):
        raise LearnerFileError(f"{p}: checksum mismatch; the file is corrupt")
    from .registry import LEARNERS  # the registry imports the learners, which import nothing of this

    kind = header.get("kind", "sarsa")  # files before kinds were SARSA
    cls = LEARNERS.get(kind)
    if cls is None:
        raise LearnerFileError(f"{p}: a {kind!r} learner, which this gripdrive does not know "
                               f"(known: {', '.join(sorted(LEARNERS))})")
    try:
        config = cls.config_from_dict(header["config"])
    except (KeyError, TypeError, ValueError) as e:
        raise LearnerFileError(f"{p}: stored configuration is invalid ({e})") from None
    if expect is not None:
        _check_compatible(p, kind, config, expect)
    try:
        return cls.restore(config, header, arrays)
    except (KeyError, ValueError, TypeError) as e:
        raise LearnerFileError(f"{p}: inconsistent contents ({e})") from None


def _check_compatible(p: Path, kind: str, found: Any, expect: Any) -> None:
    if type(found) is not type(expect):
        raise LearnerFileError(f"{p}: saved by a {kind!r} learner, but this run uses another kind")
    a, b = found.to_dict(), expect.to_dict()
    diffs = [k for k in a if k != "seed" and a[k] != b.get(k)]
    if diffs:
        k = diffs[0]
        raise LearnerFileError(f"{p}: saved with {k}={a[k]!r}, but this run uses {k}={b.get(k)!r}")
