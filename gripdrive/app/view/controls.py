"""The few controls a clinician needs, applied to a live run between ticks (the page's POSTs land on the run's
own event loop, so a control never interleaves with a tick). Each is logged with time and who."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ...learner import shaping
from ..console import now_iso
from .model import ViewModel

WHO_MAX = 40


class ControlError(ValueError):
    """A control that cannot be applied; its message is the one line the page shows (a 4xx)."""


class RunControls:
    def __init__(self, model: ViewModel, loop: Any, agent: Any, log: Callable[[dict[str, Any]], None]) -> None:
        self.model, self.loop, self.agent, self.log = model, loop, agent, log

    def apply(self, message: Any, address: str) -> dict[str, Any]:
        """Apply one control message (a JSON object); returns the log entry. Raises ControlError."""
        if not isinstance(message, dict):
            raise ControlError("a control is a JSON object")
        action = message.get("action")
        who = message.get("who", "clinician")
        if not isinstance(who, str) or not 0 < len(who.strip()) <= WHO_MAX:
            raise ControlError(f"who: a name of 1-{WHO_MAX} characters")
        handler = {"pause": self._pause, "resume": self._resume, "prefer": self._prefer,
                   "reset": self._reset}.get(action) if isinstance(action, str) else None
        if handler is None:
            raise ControlError("action: one of pause, resume, prefer, reset")
        detail = handler(message)
        entry = {"type": "control", "time": now_iso(), "t": round(time.time(), 3), "who": who.strip(),
                 "address": address, "action": action, **detail}
        self.log(entry)
        self.model.control(entry)
        return entry

    def _pause(self, _: dict[str, Any]) -> dict[str, Any]:
        self.loop.pause_learning()
        return {}

    def _resume(self, _: dict[str, Any]) -> dict[str, Any]:
        self.loop.resume_learning()
        return {}

    def _prefer(self, message: dict[str, Any]) -> dict[str, Any]:
        contexts = self.model.contexts()
        context, grip = message.get("context"), message.get("grip")
        if not isinstance(context, int) or isinstance(context, bool) or not 0 <= context < len(contexts):
            raise ControlError(f"context: an index 0-{len(contexts) - 1}")
        n_grips = self.model.task.spec.n_grips
        if not isinstance(grip, int) or isinstance(grip, bool) or not 0 <= grip < n_grips:
            raise ControlError(f"grip: an index 0-{n_grips - 1}")
        if not hasattr(self.agent, "weights"):
            raise ControlError(f"the {getattr(self.agent, 'kind', '?')} learner cannot be warm-started")
        name, obs, mask = contexts[context]
        try:
            rise = shaping.prefer_action(self.agent, obs, grip, mask)
        except ValueError as e:
            raise ControlError(str(e)) from None
        return {"context": name, "grip": grip, "q_rise": round(rise, 4)}

    def _reset(self, _: dict[str, Any]) -> dict[str, Any]:
        if not hasattr(self.agent, "weights"):
            raise ControlError(f"the {getattr(self.agent, 'kind', '?')} learner cannot be reset here")
        shaping.forget(self.agent)
        return {}
