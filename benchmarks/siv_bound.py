"""What any learner that sees only SIV's inputs can reach: a scripted searcher that knows the user (which grips
they want, how late their gesture comes) but, like SIV, not which object is in front of the hand. It tries the
user's grips most wanted first, waits exactly the user's gesture delay for the verdict, heads out on thumbs up
and tries the next grip on thumbs down or after a press. Run through the same loop, hand and simulated users
as ``experiment study`` (the same 100 users for the same seed). Prints JSON: late steps (episodes 11-15)
over the 6-step optimum, completion in episodes 11-15, presses per user.

Usage: python benchmarks/siv_bound.py [--users 100] [--variants product,product-instant,product-clean,...]
"""

from __future__ import annotations

import argparse
import asyncio
import json
from collections import Counter
from collections.abc import Mapping, Sequence
from statistics import fmean
from typing import Any, ClassVar

from gripdrive.app.experiments.studies import study_blocks
from gripdrive.clock import VirtualClock
from gripdrive.control import ControlLoop
from gripdrive.sensing.base import RollClassifier
from gripdrive.task import Task, TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches


class Config:
    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions


class OracleSearcher:
    """A Learner (gripdrive.learner.base) that does not learn: the best SIV-informed search for this user."""

    kind: ClassVar[str] = "oracle-siv"

    def __init__(self, spec: TaskSpec, preference: Sequence[int], verdict_after: int) -> None:
        self.spec, self.config, self.nonfinite_q = spec, Config(spec.n_actions), 0
        counts = Counter(preference)
        wanted = sorted(counts, key=lambda g: (-counts[g], g))
        self.order = wanted + [g for g in range(spec.n_grips) if g not in counts]
        self.verdict_after = verdict_after  # ticks after a grip is shown that the user's verdict is in
        self.idx = 0
        self.was_returning = False

    def _grip(self, obs: Mapping[str, float]) -> int | None:
        w = obs["grip_width_mm"]
        return None if w == 0 else self.spec.grip_widths_mm.index(w)

    def _act(self, obs: Mapping[str, float], mask: Sequence[bool]) -> int:
        s = self.spec
        if obs["position"] > 0:
            self.was_returning = self.was_returning or bool(obs["returning"])
            return s.toward_station if obs["returning"] or not mask[s.toward_object] else s.toward_object
        if self.was_returning:  # back after a press or a failed grasp: that grip was not the one
            self.was_returning = False
            self.idx += 1
            return self.order[self.idx % len(self.order)]
        grip = self._grip(obs)
        if grip is None:
            return self.order[self.idx % len(self.order)]
        if obs["grip_age"] < self.verdict_after:
            return grip  # wait for the verdict on this grip (selecting it again changes nothing)
        if obs["gesture"] > 0:
            return s.toward_object
        if obs["gesture"] < 0:
            self.idx += 1
            return self.order[self.idx % len(self.order)]
        return s.toward_object if obs["grip_age"] >= self.verdict_after + 2 else grip  # no verdict: go anyway

    def start(self, obs: Mapping[str, float], mask: Sequence[bool]) -> int:
        self.idx, self.was_returning = 0, False
        return self._act(obs, mask)

    def step(self, reward: float, obs: Mapping[str, float], mask: Sequence[bool]) -> int:
        return self._act(obs, mask)

    def greedy_action(self, obs: Mapping[str, float], mask: Sequence[bool]) -> int:
        return self._act(obs, mask)

    def end(self, reward: float) -> None: ...
    def truncate(self, reward: float, obs: Mapping[str, float], mask: Sequence[bool]) -> None: ...
    def abandon(self) -> None: ...


async def run_user(block: Any) -> list[Any]:
    spec, clock = block.spec, VirtualClock()
    profile = UserProfile(**dict(block.user_profile))
    user = SimulatedUser(spec, profile, preference=block.preference, seed=block.seed + 1, clock=clock.now)
    device = SimArmDevice(spec, seed=block.seed, backend="kinematic")
    # The verdict is in once the longest delay has passed (the grip_age counter starts at 0 on the change).
    agent = OracleSearcher(spec, block.preference, profile.gesture_delay_ticks[1] + 1)
    loop = ControlLoop(device, agent, Task(spec), user, user, RollClassifier(), clock,  # type: ignore[arg-type]
                       SimEpisodes(device.place_object, user, spec.n_objects, objects=block.objects),
                       observers=[UserWatches(user)], keep_records=None)
    try:
        return await loop.run(len(block.objects))
    finally:
        await device.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--users", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", default="product,product-instant,product-clean,product-instant-clean")
    args = ap.parse_args()
    variants = tuple(args.variants.split(","))
    out: dict[str, Any] = {"benchmark": "siv_bound", "users": args.users}
    for v in variants:
        blocks = [b for b in study_blocks(args.users, args.seed, variants=(v,)) if b.agent == "siv"]
        late, done, presses = [], [], []
        for b in blocks:
            records = asyncio.run(run_user(b))
            tail = [r for r in records if 10 <= r.episode <= 14]
            late.append(fmean(r.steps for r in tail))
            done.append(sum(r.outcome == "grasped" for r in tail) / len(tail))
            presses.append(sum(r.presses for r in records))
        optimum = blocks[0].spec.optimum_steps
        out[v] = {"late_steps_over_optimum": round(fmean(late) / optimum, 3),
                  "completion_11_15": round(fmean(done), 3), "presses_per_user": round(fmean(presses), 2)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
