"""Figures over episode records: what the seed measures (steps, presses, reward) and how they fall."""

from __future__ import annotations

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
    done = [r for r in records if r.outcome != "aborted"]
    known = [r.correct for r in done if r.correct is not None]
    out: dict[str, Any] = {
        "episodes": len(records),
        "aborted": len(records) - len(done),
        "grasped": sum(r.outcome == "grasped" for r in done),
        "truncated": sum(r.outcome == "truncated" for r in done),
        "total_steps": sum(r.steps for r in done),
        "total_presses": sum(r.presses for r in records),  # a press in an aborted episode was still a press
        "total_reward": round(sum(r.reward for r in done), 6),
        "correct_rate": round(sum(known) / len(known), 4) if known else None,
        "completion_rate": round(sum(r.outcome == "grasped" for r in done) / len(done), 4) if done else None,
        "presses_per_approach": (round(sum(r.presses for r in done) / approaches, 4)
                                 if (approaches := sum(r.approaches for r in done)) else None),
        # None where the preference is unknown (a real user) or was not met three episodes in a row.
        "episodes_to_learn": episodes_to_learn([preference_met(r.outcome, r.correct, r.presses) for r in done]),
        "blocks": [],
    }
    for b in blocks(len(done), n_blocks):
        chunk = [done[i] for i in b]
        ok = [r.correct for r in chunk if r.correct is not None]
        out["blocks"].append({
            "episodes": f"{b.start + 1}-{b.stop}",
            "presses_per_episode": round(fmean(r.presses for r in chunk), 3),
            "steps_per_episode": round(fmean(r.steps for r in chunk), 3),
            "correct_rate": round(sum(ok) / len(ok), 3) if ok else None,
        })
    return out
