"""Simulated-world figures: physics steps/s (moving, holding), episode reset cost, env episodes/s.

Prints JSON. Usage: python benchmarks/sim_world.py
"""

from __future__ import annotations

import json
import statistics
import time

import gymnasium as gym
import numpy as np

import sim_devices.gym_env  # noqa: F401
from gripdrive.task import TaskSpec
from sim_devices.arm import SimArm


def physics_rates(arm: SimArm) -> dict[str, float]:
    spec = arm.spec
    arm.reset(0)
    arm.select_grip(1)
    s0, t0 = arm.physics_steps, time.perf_counter()
    for _ in range(10):
        for k in list(range(1, spec.positions)) + list(range(spec.positions - 2, -1, -1)):
            arm.move_to(k)
    moving = (arm.physics_steps - s0) / (time.perf_counter() - t0)
    for k in range(1, spec.positions + 1):
        arm.move_to(k)
    assert arm.grasp().held
    s0, t0 = arm.physics_steps, time.perf_counter()
    arm._settle(4800)
    holding = (arm.physics_steps - s0) / (time.perf_counter() - t0)
    return {"moving": round(moving), "holding": round(holding)}


def reset_cost_us(arm: SimArm, n: int = 2000) -> dict[str, float]:
    arm.reset(0)
    arm.reset(1)  # both snapshots exist
    ts = []
    for i in range(n):
        t0 = time.perf_counter_ns()
        arm.reset(i % 2)
        ts.append(time.perf_counter_ns() - t0)
    return {"median": round(statistics.median(ts) / 1e3, 1), "max": round(max(ts) / 1e3, 1)}


def env_episodes_per_s(backend: str, n: int = 40) -> dict[str, float]:
    env = gym.make("gripdrive/GripSelect-v0", backend=backend)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    steps = 0
    t0 = time.perf_counter()
    for _ in range(n):
        done = False
        while not done:
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            obs, r, term, trunc, info = env.step(a)
            steps += 1
            done = term or trunc
        obs, info = env.reset()
    el = time.perf_counter() - t0
    env.close()
    return {"episodes_per_s": round(n / el, 1), "steps_per_s": round(steps / el), "mean_steps": steps / n}


def main() -> None:
    arm = SimArm(TaskSpec(), seed=0)
    out = {
        "benchmark": "sim_world",
        "physics_hz": arm.physics_hz,
        "physics_steps_per_s": physics_rates(arm),
        "reset_us": reset_cost_us(arm),
        "env_random_policy": {"pybullet": env_episodes_per_s("pybullet"),
                              "kinematic": env_episodes_per_s("kinematic", 200)},
        "reference_steps_per_s": {"moving": 60000, "holding": 25000},
    }
    arm.close()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
