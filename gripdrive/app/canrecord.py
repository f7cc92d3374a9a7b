"""``run --record FILE``: the run's CAN traffic, both directions, in python-can's log formats.

The format follows the suffix, as python-can's logger chooses it (.blf, .asc, .log for candump, .csv, .trc,
...), so cantools, can-utils and python-can's player read the file. It is written under a temporary name and put
in place when the run ends; a run that never heard the hand (nothing received) leaves an existing recording as
it was.
"""

from __future__ import annotations

import os
from pathlib import Path

import can

from .errors import UsageError
from .runlog import partial_path


class CanRecording:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.frames = 0
        self.received = 0
        self._tmp = partial_path(path)
        try:
            self._writer = can.Logger(str(self._tmp))
        except (ValueError, OSError) as e:
            self._tmp.unlink(missing_ok=True)
            raise UsageError(f"--record {path}: {e}") from None

    def __call__(self, msg: can.Message) -> None:
        """One frame, sent or received (a CanHand recorder)."""
        self.frames += 1
        self.received += msg.is_rx
        self._writer(msg)

    def close(self) -> None:
        self._writer.stop()
        if self.received:
            os.replace(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)
