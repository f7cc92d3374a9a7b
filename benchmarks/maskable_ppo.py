"""sb3-contrib's MaskablePPO on the Gymnasium env (kinematic arm, the env's default product reward):
train for N steps, then report completion rate and presses per episode of the greedy policy.

Needs the `rl` extra (pip install -e '.[rl]': sb3-contrib and PyTorch, ~1 GB; not in the test command).

    python benchmarks/maskable_ppo.py [--steps 20000] [--episodes 200] [--features siv] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import sim_devices.gym_env  # noqa: F401  (registers the env)


def evaluate(model, env: gym.Env, episodes: int, seed: int) -> dict[str, float]:  # type: ignore[no-untyped-def]
    done_count = presses = steps = 0
    obs, info = env.reset(seed=seed)
    for _ in range(episodes):
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = model.predict(obs, action_masks=env.unwrapped.action_masks(), deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            steps += 1
        done_count += int(terminated)
        presses += info["presses"]
        obs, info = env.reset()
    return {"completion_rate": round(done_count / episodes, 3), "presses_per_episode": round(presses / episodes, 3),
            "steps_per_episode": round(steps / episodes, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--features", default="siv", choices=["siv", "baseline", "nosiv"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from sb3_contrib import MaskablePPO  # the rl extra

    env = gym.make("gripdrive/GripSelect-v0", features=args.features, backend="kinematic")
    model = MaskablePPO("MlpPolicy", env, seed=args.seed, verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    train_s = time.perf_counter() - t0
    result = {"benchmark": "maskable_ppo", "features": args.features, "train_steps": args.steps,
              "train_s": round(train_s, 1), "eval_episodes": args.episodes,
              **evaluate(model, gym.make("gripdrive/GripSelect-v0", features=args.features, backend="kinematic"),
                         args.episodes, args.seed + 1000)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
