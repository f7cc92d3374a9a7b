"""The run log: JSON Lines, one record per episode always, one per tick on request.

Schema (version 1), one JSON object per line, by ``type``:
* ``run``: ``schema``, ``run_id``, ``started`` (ISO time), ``agent`` (feature set), ``seed``, ``device``,
  ``sensor``, ``user`` (sim | real), ``settings`` (every setting in force).
* ``episode``: ``run_id``, ``agent``, ``episode`` (0-based), ``object`` (class index), ``object_size_mm``,
  ``preferred_grip`` (index, or null when unknown), ``final_grip``, ``correct`` (final grip is the
  preferred one; null if unknown or not grasped), ``steps`` (learner actions), ``presses``, ``reward``
  (sum over the episode), ``outcome`` (grasped | truncated | aborted).
* ``tick`` (with ``--log-ticks``): ``tick``, ``episode``, ``t`` (clock seconds), ``position``, ``phase``
  (station | moving | returning | grasped), ``grip``,
  ``gesture`` (-1/0/1), ``presses`` (this tick), ``reward``, ``action`` (name or null), ``command``.
* ``control`` (with ``--view``): a clinician's control: ``time``, ``t``, ``who``, ``address``, ``action`` (pause |
  resume | prefer | reset) and, for prefer, ``context``, ``grip``, ``q_rise``.
* ``summary``: the run's summary (as ``--json`` prints it).
Every seed figure (steps, presses, reward per agent, run and episode) is a sum or mean over ``episode``
records.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

SCHEMA_VERSION = 1


class RunLog:
    """Writes to a temporary file next to ``path`` and puts it in place at ``close()`` only if the run got going
    (``started`` set once its device and sensor were up, or an episode was logged): a run that failed at
    start-up (an unreachable hand) leaves an existing log as it was.
    Partial logs of runs killed before they could close (their process gone) are removed at the next start."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path else None
        self.episodes = 0
        self.started = False
        self._tmp: Path | None = None
        self._f: IO[str] | None = None
        if self.path is not None:
            self._tmp = partial_path(self.path)
            self._f = open(self._tmp, "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: dict[str, Any]) -> None:
        if self._f is not None:
            self._f.write(json.dumps(record, separators=(",", ":")) + "\n")
            if record.get("type") == "episode":
                self.episodes += 1

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is None or self._tmp is None or self.path is None:
            return
        self._f.close()
        self._f = None
        if self.started or self.episodes:
            os.replace(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)


def partial_path(path: Path) -> Path:
    """Where this process writes ``path`` until it is complete: ``.NAME.PID.partial`` beside it, keeping the
    suffix last for writers that choose their format by it (``.NAME.PID.partial.blf``). Partial files of
    processes that are gone are removed first."""
    _remove_stale_partials(path)
    tail = f".partial{path.suffix}" if path.suffix and path.suffix != ".jsonl" else ".partial"
    return path.parent / f".{path.name}.{os.getpid()}{tail}"


def _remove_stale_partials(path: Path) -> None:
    for stale in path.parent.glob(f".{path.name}.*.partial*"):
        pid = stale.name[len(path.name) + 2:].split(".", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            stale.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
