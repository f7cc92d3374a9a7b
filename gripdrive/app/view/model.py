"""What the clinician's page shows, as plain JSON-able data: kept up to date by a run (its tick and episode
records) or filled from a finished run's log. Two parts, so a page at 10 updates a second costs the 10 Hz loop
little: ``now()`` (the hand and the user this tick, small) and ``history()`` (episodes, plots, the learner's
beliefs; rebuilt only when ``version`` changed: an episode ended or a control was applied)."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterable
from typing import Any

import numpy as np

from ...episode import EpisodeTracker
from ...sensing.base import Gesture
from ...task import Task

EPISODES_KEPT = 2000  # for the plots and the table; older ones are in the run log
GESTURE_NAMES = {-1: "thumbs down", 0: "unknown", 1: "thumbs up"}


class ViewModel:
    def __init__(self, task: Task, run_info: dict[str, Any], mode: str = "live") -> None:
        self.task, self.run_info, self.mode = task, dict(run_info), mode
        self.version = 0  # bumped whenever history() would change
        self.last_tick: dict[str, Any] | None = None
        self.episodes: deque[dict[str, Any]] = deque(maxlen=EPISODES_KEPT)
        self.controls: deque[dict[str, Any]] = deque(maxlen=200)
        self.presses_total = 0
        self.last_press: dict[str, Any] | None = None
        self.completed = self.finished = 0
        self.streak = 0
        self.episodes_to_learn: int | None = None
        # Live sources, where there is a run (None in a replay).
        self.loop: Any = None
        self.device: Any = None
        self.sensor: Any = None
        self.classifier: Any = None
        self.agent: Any = None

    # ----- fed by the run or the log ----------------------------------------------------------------------
    def tick(self, record: dict[str, Any]) -> None:
        self.last_tick = record
        if record.get("presses"):
            self.presses_total += 1
            self.last_press = {"tick": record["tick"], "episode": record["episode"], "at": time.time()}

    def episode(self, row: dict[str, Any]) -> None:
        self.episodes.append(row)
        if row["outcome"] != "aborted":
            self.finished += 1
            self.completed += row["outcome"] == "grasped"
            met = row["outcome"] == "grasped" and row.get("correct") is True and row["presses"] == 0
            self.streak = self.streak + 1 if met else 0
            if self.episodes_to_learn is None and self.streak >= 3:
                self.episodes_to_learn = self.finished
        self.version += 1

    def control(self, entry: dict[str, Any]) -> None:
        self.controls.append(entry)
        self.version += 1

    # ----- what the page gets -----------------------------------------------------------------------------
    def now(self) -> dict[str, Any]:
        t = self.last_tick or {}
        out: dict[str, Any] = {"mode": self.mode, "tick": t.get("tick"), "episode": t.get("episode"),
                               "position": t.get("position"), "phase": t.get("phase"), "grip": t.get("grip"),
                               "command": t.get("command"),
                               "action": t.get("action"), "gesture": GESTURE_NAMES.get(t.get("gesture", 0)),
                               "presses_total": self.presses_total, "last_press": self.last_press,
                               "learning": None if self.loop is None else self.loop.learning}
        if self.device is not None:
            state = self.device.last_state
            out["device"] = {"lifecycle": self.device.lifecycle.name, "faults": _fault_names(state.faults),
                             "heartbeat_age_s": _age(getattr(self.device, "last_heartbeat", None))}
        if self.sensor is not None:
            sample = self.sensor.latest()
            out["roll_deg"] = None if sample is None else round(sample.roll_deg, 1)
            out["sensor"] = self.sensor.health()
        if self.classifier is not None and hasattr(self.classifier, "up_min_deg"):
            c = self.classifier
            out["thresholds"] = {"up": [c.up_min_deg, c.up_max_deg], "down": [c.down_min_deg, c.down_max_deg]}
        return out

    def history(self) -> dict[str, Any]:
        rows = list(self.episodes)
        done = [r for r in rows if r["outcome"] != "aborted"]
        return {
            "version": self.version, "run": self.run_info, "grips": self.task.spec.n_grips,
            "episodes": rows[-200:],
            "presses_per_episode": [r["presses"] for r in done],
            "steps_per_episode": [r["steps"] for r in done],
            "completion_rate": round(self.completed / self.finished, 4) if self.finished else None,
            "episodes_to_learn": self.episodes_to_learn, "episodes_done": self.finished,
            "controls": list(self.controls)[-50:],
            "beliefs": self.beliefs(),
        }

    # ----- the learner's beliefs --------------------------------------------------------------------------
    def contexts(self) -> list[tuple[str, dict[str, float], list[bool]]]:
        """The start states the learner can tell apart (at the station, before a grip): by object for the
        baseline features, by gesture for SIV, one for features that see neither. (name, obs, mask) each."""
        features = self.run_info.get("agent", "siv")
        tracker = EpisodeTracker(self.task)
        out = []
        if features == "baseline":
            for obj in range(self.task.spec.n_objects):
                tracker.begin(obj)
                size = self.task.spec.object_sizes_mm[obj]
                out.append((f"object {obj + 1} ({size:g} mm)", tracker.features(0), self.task.mask(tracker.state)))
        elif features == "siv":
            tracker.begin(0)
            for g in (Gesture.UP, Gesture.UNKNOWN, Gesture.DOWN):
                out.append((f"gesture {GESTURE_NAMES[int(g)]}", tracker.features(int(g)),
                            self.task.mask(tracker.state)))
        else:
            tracker.begin(0)
            out.append(("any object", tracker.features(0), self.task.mask(tracker.state)))
        return out

    def beliefs(self) -> dict[str, Any] | None:
        agent = self.agent
        if agent is None or not hasattr(agent, "q_values"):
            return None
        n_grips = self.task.spec.n_grips
        rows = []
        for name, obs, mask in self.contexts():
            q = np.asarray(agent.q_values(obs), dtype=float)
            grips = [g for g in range(n_grips) if mask[g]]
            best = max(q[g] for g in grips)
            picks = [g for g in grips if q[g] == best]  # not greedy_action: that would draw from the rng
            rows.append({"context": name, "q": [round(float(q[g]), 4) for g in range(n_grips)],
                         "pick": picks[0] if len(picks) == 1 else None, "tied": len(picks) > 1})
        return {"kind": getattr(agent, "kind", "?"), "epsilon": getattr(agent.config, "epsilon", None),
                "steps": getattr(agent, "steps", None), "episodes": getattr(agent, "episodes", None),
                "contexts": rows}

    # ----- a finished run ------------------------------------------------------------------------------------
    @classmethod
    def from_log(cls, records: Iterable[dict[str, Any]], task_for: Any) -> ViewModel:
        """From a run log's records (``gripdrive.app.runlog``); ``task_for(settings)`` builds its task."""
        model: ViewModel | None = None
        for rec in records:
            kind = rec.get("type")
            if kind == "run":
                model = cls(task_for(rec.get("settings", {})), {k: rec.get(k) for k in
                            ("run_id", "agent", "seed", "device", "sensor", "user", "started")}, mode="replay")
            elif model is None:
                raise ValueError("the log does not begin with a run record")
            elif kind == "episode":
                model.episode(rec)
            elif kind == "tick":
                model.tick(rec)
            elif kind == "control":
                model.control(rec)
        if model is None:
            raise ValueError("no run record in the log")
        return model


def _fault_names(faults: Any) -> list[str]:
    return [f.name for f in type(faults) if f.value and f in faults and f.name]


def _age(t: float | None) -> float | None:
    return None if t is None else round(time.monotonic() - t, 3)
