"""One experimental block: one agent, one simulated user, a fixed object sequence — run through the real
control loop (virtual clock) against the simulated hand. Blocks are independent and seeded, so they can
run in any order, in any process (local pool or Ray), and give the same rows."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import Any

from ...clock import VirtualClock
from ...control import ControlLoop
from ...learner import load, make_learner
from ...sensing.base import RollClassifier
from ...task import Task, TaskSpec
from ..metrics import episode_row

OUTCOME_FIELDS = ("study", "variant", "user", "run", "agent", "order", "episode", "object", "object_size_mm",
                  "preferred_grip", "final_grip", "correct", "steps", "presses", "reward", "outcome", "approaches",
                  "optimum_steps")


@dataclass(frozen=True)
class Block:
    agent: str  # feature set: baseline | siv | nosiv
    objects: tuple[int, ...]  # object class per episode
    preference: tuple[int, ...]
    seed: int
    study: str = "paper"
    variant: str = "seed"
    user: int = 0
    run: int = 0
    order: int = 0  # position in the (blind, shuffled) running order
    spec: TaskSpec = field(default_factory=TaskSpec)
    learner: tuple[tuple[str, Any], ...] = ()  # learner options, e.g. (("q_learning", True),); "kind" picks one
    user_profile: tuple[tuple[str, Any], ...] = ()  # UserProfile overrides
    arm: str = "pybullet"
    start_from: str | None = None  # a learner file (a prior) to start from instead of a fresh learner


def block_learner(block: Block) -> Any:
    """The block's learner: fresh from its options, or a copy of ``start_from`` (its random source reseeded
    from the block, so blocks stay independent and reproducible)."""
    if block.start_from is not None:
        agent = load(block.start_from)
        agent.rng.seed(block.seed + 2)
        return agent
    options = {"features": block.agent, **dict(block.learner)}
    return make_learner(options.pop("kind", "sarsa"), block.spec.n_actions, options, block.seed + 2)


def train_on(blocks: list[Block], agent: Any = None) -> Any:
    """One learner carried through ``blocks`` in order (users one after another): a prior for new users."""
    for block in blocks:
        agent = agent if agent is not None else block_learner(block)
        asyncio.run(_run(block, agent))
    return agent


def run_block(block: Block) -> list[dict[str, Any]]:
    return asyncio.run(_run(block))


async def _run(block: Block, agent: Any = None) -> list[dict[str, Any]]:
    from sim_devices.device import SimArmDevice
    from sim_devices.user import SimulatedUser, UserProfile
    from sim_devices.world import SimEpisodes, UserWatches

    spec = block.spec
    clock = VirtualClock()
    user = SimulatedUser(spec, UserProfile(**dict(block.user_profile)), preference=block.preference,
                         seed=block.seed + 1, clock=clock.now)
    device = SimArmDevice(spec, seed=block.seed, backend=block.arm)
    agent = agent if agent is not None else block_learner(block)
    loop = ControlLoop(device, agent, Task(spec), user, user, RollClassifier(), clock,
                       SimEpisodes(device.place_object, user, spec.n_objects, objects=block.objects),
                       observers=[UserWatches(user)], keep_records=None)
    try:
        records = await loop.run(len(block.objects))
    finally:
        await device.close()
    rows = []
    for r in records:
        rows.append({"study": block.study, "variant": block.variant, "user": block.user, "run": block.run,
                     "agent": block.agent, "order": block.order, **episode_row(r, spec),
                     "episode": r.episode + 1,  # studies count episodes from 1
                     "optimum_steps": spec.optimum_steps})
    return rows


def run_blocks(blocks: list[Block], executor: str = "local", workers: int | None = None,
               progress=None) -> list[dict[str, Any]]:  # type: ignore[no-untyped-def]
    """All blocks' rows, sorted (so the output does not depend on the executor or on timing)."""
    rows: list[dict[str, Any]] = []
    if executor == "ray":
        results = _run_ray(blocks, progress)
    elif executor == "serial" or len(blocks) == 1:
        results = []
        for i, b in enumerate(blocks):
            results.append(run_block(b))
            if progress:
                progress(i + 1, len(blocks), b)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        results = []
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_block, b): b for b in blocks}
            for i, fut in enumerate(as_completed(futures)):
                results.append(fut.result())
                if progress:
                    progress(i + 1, len(blocks), futures[fut])
    for r in results:
        rows.extend(r)
    rows.sort(key=lambda r: (r["study"], r["variant"], r["user"], r["run"], r["agent"], r["episode"]))
    return rows


def _run_ray(blocks: list[Block], progress) -> list[list[dict[str, Any]]]:  # type: ignore[no-untyped-def]
    try:
        import ray  # type: ignore[import-not-found]
    except ImportError:
        from ..errors import UsageError

        raise UsageError("--executor ray needs Ray: pip install 'ray[default]'") from None
    if not ray.is_initialized():
        ray.init(ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(run_block)
    pending = [remote.remote(b) for b in blocks]
    out = ray.get(pending)
    if progress:
        progress(len(blocks), len(blocks), blocks[-1])
    return out
