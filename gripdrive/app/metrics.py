"""Figures over episode records: what the seed measures (steps, presses, reward) and how they fall."""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from statistics import fmean
from typing import Any, Protocol


class EpisodeLike(Protocol):
    steps: int
    presses: int
    reward: float
    outcome: str
    approaches: int

    @property
    def correct(self) -> bool | None: ...


def episode_row(r: Any, spec: Any) -> dict[str, Any]:
    """One episode record (control.EpisodeRecord) as the run log and the experiments write it."""
    return {"episode": r.episode, "object": r.object_class, "object_size_mm": spec.object_sizes_mm[r.object_class],
            "preferred_grip": r.preferred_grip, "final_grip": r.final_grip, "correct": r.correct,
            "steps": r.steps, "presses": r.presses, "reward": r.reward, "outcome": r.outcome,
            "approaches": r.approaches}


def episodes_to_learn(met: Sequence[bool], run: int = 3) -> int | None:
    """The episode (1-based) by which the user's preference is met: the last of the first ``run`` episodes
    in a row that ``met`` it (completed with the wanted grip and no press). None if it never was."""
    streak = 0
    for i, ok in enumerate(met):
        streak = streak + 1 if ok else 0
        if streak >= run:
            return i + 1
    return None


def preference_met(outcome: str, correct: bool | None, presses: int) -> bool:
    """An episode that did the job: the object held with the wanted grip, and no press."""
    return outcome == "grasped" and correct is True and presses == 0


def blocks(n: int, k: int) -> list[range]:
    """``n`` episodes in ``k`` nearly equal consecutive blocks (fewer if n < k; none if n == 0)."""
    if n <= 0:
        return []
    k = max(1, min(k, n))
    edges = [round(i * n / k) for i in range(k + 1)]
    return [range(edges[i], edges[i + 1]) for i in range(k)]


def summarize(records: Sequence[EpisodeLike], n_blocks: int = 5) -> dict[str, Any]:
    """The run's figures over all its episode records (see :class:`RunningSummary`)."""
    running = RunningSummary()
    for r in records:
        running.add(r)
    return running.result(n_blocks)


class RunningSummary:
    """The same figures, fed one episode at a time: totals as sums, and per finished episode only what the
    blocks need (presses, steps, wanted grip or not: 4 bytes), so a day-long run stays small."""

    def __init__(self) -> None:
        self.episodes = self.aborted = self.grasped = self.truncated = 0
        self.total_steps = self.total_presses = self.done_presses = self.approaches = 0
        self.total_reward = 0.0
        self.correct_known = self.correct = 0
        self._presses = array("H")  # per finished episode, for the blocks
        self._steps = array("H")
        self._correct = array("b")  # 1 wanted grip, 0 not, -1 unknown
        self._streak = 0
        self.episodes_to_learn: int | None = None

    def add(self, r: EpisodeLike) -> None:
        self.episodes += 1
        self.total_presses += r.presses  # a press in an aborted episode was still a press
        if r.outcome == "aborted":
            self.aborted += 1
            return
        self.grasped += r.outcome == "grasped"
        self.truncated += r.outcome == "truncated"
        self.total_steps += r.steps
        self.done_presses += r.presses
        self.total_reward += r.reward
        self.approaches += r.approaches
        if r.correct is not None:
            self.correct_known += 1
            self.correct += r.correct
        self._presses.append(min(r.presses, 0xFFFF))
        self._steps.append(min(r.steps, 0xFFFF))
        self._correct.append(-1 if r.correct is None else int(r.correct))
        # None where the preference is unknown (a real user) or was not met three episodes in a row.
        self._streak = self._streak + 1 if preference_met(r.outcome, r.correct, r.presses) else 0
        if self.episodes_to_learn is None and self._streak >= 3:
            self.episodes_to_learn = len(self._presses)

    def result(self, n_blocks: int = 5) -> dict[str, Any]:
        done = len(self._presses)
        out: dict[str, Any] = {
            "episodes": self.episodes,
            "aborted": self.aborted,
            "grasped": self.grasped,
            "truncated": self.truncated,
            "total_steps": self.total_steps,
            "total_presses": self.total_presses,
            "total_reward": round(self.total_reward, 6),
            "correct_rate": round(self.correct / self.correct_known, 4) if self.correct_known else None,
            "completion_rate": round(self.grasped / done, 4) if done else None,
            "presses_per_approach": round(self.done_presses / self.approaches, 4) if self.approaches else None,
            "episodes_to_learn": self.episodes_to_learn,
            "blocks": [],
        }
        for b in blocks(done, n_blocks):
            ok = [self._correct[i] for i in b if self._correct[i] >= 0]
            out["blocks"].append({
                "episodes": f"{b.start + 1}-{b.stop}",
                "presses_per_episode": round(fmean(self._presses[i] for i in b), 3),
                "steps_per_episode": round(fmean(self._steps[i] for i in b), 3),
                "correct_rate": round(sum(ok) / len(ok), 3) if ok else None,
            })
        return out
