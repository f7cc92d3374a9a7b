"""The run log: JSON Lines, one record per episode always, one per tick on request.

Schema (version 1), one JSON object per line, by ``type``:
* ``run``: ``schema``, ``run_id``, ``started`` (ISO time), ``agent`` (feature set), ``seed``, ``device``,
  ``sensor``, ``user`` (sim | real), ``settings`` (every setting in force).
* ``episode``: ``run_id``, ``agent``, ``episode`` (0-based), ``object`` (class index), ``object_size_mm``,
  ``preferred_grip`` (index, or null when unknown), ``final_grip``, ``correct`` (final grip is the
  preferred one; null if unknown or not grasped), ``steps`` (learner actions), ``presses``, ``reward``
  (sum over the episode), ``outcome`` (grasped | truncated | aborted).
* ``tick`` (with ``--log-ticks``): ``tick``, ``episode``, ``t`` (clock seconds), ``position``, ``grip``,
  ``hand_state`` (-1/0/1), ``presses`` (this tick), ``reward``, ``action`` (name or null), ``command``.
* ``summary``: the run's summary (as ``--json`` prints it).
Every seed figure (steps, presses, reward per agent, run and episode) is a sum or mean over ``episode``
records.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any

SCHEMA_VERSION = 1


class RunLog:
    def __init__(self, path: str | Path | None) -> None:
        self._f: IO[str] | None = open(path, "w", encoding="utf-8") if path else None  # noqa: SIM115

    def write(self, record: dict[str, Any]) -> None:
        if self._f is not None:
            self._f.write(json.dumps(record, separators=(",", ":")) + "\n")

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
