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

from .agent import AgentConfig, SarsaAgent
from .tiles import IndexHashTable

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


def _arrays(agent: SarsaAgent) -> dict[str, np.ndarray]:
    items = agent.coder.iht.items()
    width = len(agent.features.fields) + 1
    coords = np.array([c for c, _ in items], dtype=np.int64).reshape(len(items), width)
    arrays = {
        "weights": agent.weights,
        "tile_coords": coords,
        "tile_index": np.array([i for _, i in items], dtype=np.int64),
    }
    if agent.traces is not None:
        arrays["traces"] = agent.traces
    if agent.last_features is not None:
        arrays["last_features"] = agent.last_features.astype(np.int64)
    return arrays


def dumps_header(agent: SarsaAgent, arrays: dict[str, np.ndarray]) -> bytes:
    version, internal, gauss = agent.rng.getstate()
    header = {
        "format": FORMAT,
        "schema": SCHEMA_VERSION,
        "config": agent.config.to_dict(),
        "rng_state": [version, list(internal), gauss],
        "episodes": agent.episodes,
        "steps": agent.steps,
        "last_action": agent.last_action,
        "q_old": agent.q_old,
        "q_last": agent.q_last,  # cached Q of the last action: continuing bit for bit needs it
        "overfull_count": agent.coder.iht.overfull_count,
        "sha256": _digest(arrays),
    }
    return json.dumps(header, sort_keys=True).encode()


def save(agent: SarsaAgent, path: str | os.PathLike[str]) -> Path:
    """Write ``agent`` to ``path`` atomically; returns the path."""
    target = Path(path)
    arrays = _arrays(agent)
    header = np.frombuffer(dumps_header(agent, arrays), dtype=np.uint8)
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


def load(path: str | os.PathLike[str], expect: AgentConfig | None = None) -> SarsaAgent:
    """Read an agent; with ``expect``, refuse a file whose configuration differs (ignoring the seed)."""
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
        header: dict[str, Any] = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LearnerFileError(f"{p}: header is corrupt ({e})") from None
    if header.get("format") != FORMAT:
        raise LearnerFileError(f"{p}: format {header.get('format')!r}, expected {FORMAT!r}")
    if header.get("schema") != SCHEMA_VERSION:
        raise LearnerFileError(f"{p}: schema version {header.get('schema')}, this gripdrive reads "
                               f"{SCHEMA_VERSION}")
    if _digest(arrays) != header.get("sha256"):
        raise LearnerFileError(f"{p}: checksum mismatch; the file is corrupt")
    try:
        config = AgentConfig(**header["config"])
    except (TypeError, ValueError) as e:
        raise LearnerFileError(f"{p}: stored configuration is invalid ({e})") from None
    if expect is not None:
        _check_compatible(p, config, expect)
    return _rebuild(p, config, header, arrays)


def _check_compatible(p: Path, found: AgentConfig, expect: AgentConfig) -> None:
    a, b = found.to_dict(), expect.to_dict()
    diffs = [k for k in a if k != "seed" and a[k] != b[k]]
    if diffs:
        k = diffs[0]
        raise LearnerFileError(f"{p}: saved with {k}={a[k]!r}, but this run uses {k}={b[k]!r}")


def _rebuild(p: Path, config: AgentConfig, header: dict[str, Any], arrays: dict[str, np.ndarray]
             ) -> SarsaAgent:
    agent = SarsaAgent(config)
    try:
        weights = arrays["weights"]
        if weights.shape != agent.weights.shape or weights.dtype != agent.weights.dtype:
            raise ValueError(f"weights have shape {weights.shape}, expected {agent.weights.shape}")
        agent.weights[...] = weights
        if agent.traces is not None:
            agent.traces[...] = arrays["traces"]
        iht = IndexHashTable.from_items(
            config.table_size,
            list(zip(arrays["tile_coords"].tolist(), arrays["tile_index"].tolist(), strict=True)),
            int(header["overfull_count"]),
        )
        agent.coder.replace_table(iht)
        agent.forget_feature_cache()
        version, internal, gauss = header["rng_state"]
        agent.rng.setstate((version, tuple(internal), gauss))
        agent.episodes, agent.steps = int(header["episodes"]), int(header["steps"])
        agent.last_action = header["last_action"]
        agent.q_old = float(header["q_old"])
        agent.q_last = header.get("q_last")
        if "last_features" in arrays:
            agent.last_features = arrays["last_features"].astype(np.intp)
    except (KeyError, ValueError, TypeError) as e:
        raise LearnerFileError(f"{p}: inconsistent contents ({e})") from None
    return agent
