"""What a run shows while it runs: a line per episode on stdout and, on a terminal only, a progress bar and a
live line on stderr (tick, position, grip, gesture; each press confirmed as it is counted)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from ..control import EpisodeRecord
from ..task import Task

GESTURE_WORDS = {-1: "down", 0: "-", 1: "up"}
LIVE_PERIOD_S = 0.2  # the live line is redrawn at most 5 times a second
PRESS_SHOWN_S = 1.5  # "press counted" stays on the live line this long


class Progress:
    def __init__(self, total: int, task: Task, quiet: bool, live: bool = False,
                 err: TextIO | None = None, out: TextIO | None = None) -> None:
        self.total, self.task, self.quiet = total, task, quiet
        self.err, self.out = err or sys.stderr, out or sys.stdout
        terminal = self.err.isatty() and not quiet
        self.bar = terminal
        self.live = terminal and live  # real time only: a virtual-clock run is over before a line can be read
        self.presses = 0
        self._episode_presses = 0
        self._drawn_at = float("-inf")
        self._press_at = float("-inf")
        self._shown = False

    # ----- per episode ----------------------------------------------------------------------------------
    def episode(self, r: EpisodeRecord) -> None:
        self.presses += r.presses
        self._episode_presses = 0
        if self.quiet:
            return
        spec = self.task.spec
        grip = "-" if r.final_grip is None else str(r.final_grip + 1)
        wanted = "" if r.preferred_grip is None else f" (wanted {r.preferred_grip + 1})"
        size = spec.object_sizes_mm[r.object_class]
        self.clear()
        print(f"episode {r.episode + 1:3d}/{self.total}  object {r.object_class + 1} ({size:.0f} mm)  "
              f"grip {grip}{wanted}  steps {r.steps:3d}  presses {r.presses}  {r.outcome}", file=self.out,
              flush=True)
        if self.bar and not self.live:
            self._draw(self._bar(r.episode + 1))

    def _bar(self, done: int) -> str:
        filled = int(30 * done / self.total) if self.total else 30
        return f"[{'#' * filled}{'.' * (30 - filled)}] {done}/{self.total} episodes, {self.presses} presses"

    # ----- per tick (real time, on a terminal) -----------------------------------------------------------
    def tick(self, record: dict[str, Any]) -> None:
        """The live line from a tick record (ControlLoop's ``on_tick``)."""
        if not self.live:
            return
        now = time.monotonic()
        if record.get("presses"):
            self._episode_presses += 1
            self._press_at = now
            self._drawn_at = float("-inf")  # confirm a press at once
        if now - self._drawn_at < LIVE_PERIOD_S:
            return
        self._drawn_at = now
        grip = "-" if record.get("grip") is None else str(record["grip"] + 1)
        pressed = f"  PRESS counted ({self._episode_presses} this episode)" if now - self._press_at < PRESS_SHOWN_S \
            else ""
        self._draw(f"episode {record['episode'] + 1}/{self.total}  tick {record['tick']}  position "
                   f"{record['position']}  grip {grip}  gesture {GESTURE_WORDS.get(record['gesture'], '?')}  "
                   f"{record['action'] or record['command'].lower()}{pressed}")

    # ----- the terminal line ------------------------------------------------------------------------------
    def _draw(self, text: str) -> None:
        self.err.write("\r\x1b[K" + text)
        self.err.flush()
        self._shown = True

    def clear(self) -> None:
        """Remove the bar or live line (before an episode line, a message, or the end)."""
        if self._shown:
            self.err.write("\r\x1b[K")
            self.err.flush()
            self._shown = False

    def close(self) -> None:
        self.clear()
