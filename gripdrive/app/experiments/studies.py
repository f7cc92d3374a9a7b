"""The seed's protocol (``paper``), the many-users study (``study``) and preference drift (``drift``).

paper: 3 agents x 3 runs x 15 episodes, 2 objects, 4 grips. Each run is a new simulated user with a random
preference (grips) and a random object sequence (object sizes); every agent of a run meets the same user
and sequence (a paired design); the running order of the 9 agent x run blocks is shuffled (agent order
randomised, and the user never knows which agent it faces: blind by construction).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...learner import PRODUCT_LEARNER, PRODUCT_STEP_REWARD
from ...task import TaskSpec
from ..metrics import episodes_to_learn, preference_met
from . import output
from .blocks import Block, run_blocks
from .stats import bootstrap_ci, group, mean, ratio_ci, total

AGENTS = ("baseline", "siv", "nosiv")


def _preference(spec: TaskSpec, rng: random.Random) -> tuple[int, ...]:
    from sim_devices.user import random_preference

    return random_preference(spec, rng)


@dataclass(frozen=True)
class Overrides:
    """Settings a study's ``--config`` file sets explicitly, applied to every block over its variant."""

    task: tuple[tuple[str, Any], ...] = ()
    learner: tuple[tuple[str, Any], ...] = ()
    user: tuple[tuple[str, Any], ...] = ()

    def spec(self, spec: TaskSpec) -> TaskSpec:
        return replace(spec, **dict(self.task)) if self.task else spec


# ----- the seed's protocol ------------------------------------------------------------------------------------
def paper_blocks(seed: int = 0, runs: int = 3, episodes: int = 15, arm: str = "pybullet",
                 overrides: Overrides | None = None) -> list[Block]:
    overrides = overrides or Overrides()
    spec = overrides.spec(TaskSpec())
    rng = random.Random(seed)
    blocks = []
    for run in range(1, runs + 1):
        pref = _preference(spec, rng)
        objects = tuple(rng.randrange(spec.n_objects) for _ in range(episodes))
        user_seed = rng.randrange(2**31)
        for agent in AGENTS:
            blocks.append(Block(agent, objects, pref, seed=user_seed, study="paper", run=run, spec=spec, arm=arm,
                                learner=overrides.learner, user_profile=overrides.user))
    rng.shuffle(blocks)
    return [replace(b, order=i + 1) for i, b in enumerate(blocks)]


def paper_figures(rows: list[dict[str, Any]], out_dir: Path, seed: int = 0) -> list[Path]:
    runs = sorted({r["run"] for r in rows})
    by = group(rows, "agent", "run")
    steps = {a: [mean(by[(a, run)], "steps") for run in runs] for a in AGENTS}
    presses = {a: [mean(by[(a, run)], "presses") for run in runs] for a in AGENTS}
    per_agent = group(rows, "agent")
    labels = list(AGENTS)
    episodes = len(by[(AGENTS[0], runs[0])]) if runs else 0
    caption = f"the seed's protocol, seed {seed}: {len(runs)} runs × {episodes} episodes per method"
    figs = [
        output.grouped_figure(out_dir / "fig_a_steps_per_run.png", "(a) average steps per run",
                              [f"run {r}" for r in runs], steps, "steps / episode", caption=caption),
        output.grouped_figure(out_dir / "fig_b_presses_per_run.png", "(b) average presses per run",
                              [f"run {r}" for r in runs], presses, "presses / episode", caption=caption),
        output.bar_figure(out_dir / "fig_c_total_steps.png", "(c) total steps per method", labels,
                          [total(per_agent[(a,)], "steps") for a in labels], "steps", caption=caption),
        output.bar_figure(out_dir / "fig_d_total_reward.png", "(d) total reward per method", labels,
                          [total(per_agent[(a,)], "reward") for a in labels], "reward", caption=caption),
        output.bar_figure(out_dir / "fig_e_total_presses.png", "(e) total presses per method", labels,
                          [total(per_agent[(a,)], "presses") for a in labels], "presses", caption=caption),
    ]
    return figs


def paper_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    per_agent = group(rows, "agent")
    out: dict[str, Any] = {"episodes": len(rows)}
    for a in AGENTS:
        rs = per_agent.get((a,), [])
        out[a] = {"total_steps": total(rs, "steps"), "total_presses": total(rs, "presses"),
                  "total_reward": total(rs, "reward"), "grasped": sum(r["outcome"] == "grasped" for r in rs),
                  "truncated": sum(r["outcome"] == "truncated" for r in rs)}
    by_run = group(rows, "agent", "run")
    out["steps_per_run"] = {a: [mean(by_run[(a, run)], "steps") for run in sorted({r["run"] for r in rows})]
                            for a in AGENTS}
    return out


# ----- many simulated users -----------------------------------------------------------------------------------
def random_profile(rng: random.Random) -> tuple[tuple[str, Any], ...]:
    """One simulated user's reaction times and error rates, as the first build drew them."""
    lo = rng.randint(0, 2)
    plo = rng.randint(lo + 1, lo + 3)
    return (("gesture_delay_ticks", (lo, lo + rng.randint(0, 2))), ("press_delay_ticks", (plo, plo + 2)),
            ("gesture_error_rate", round(rng.uniform(0.0, 0.15), 3)),
            ("dropout_rate", round(rng.uniform(0.0, 0.05), 3)), ("roll_noise_deg", round(rng.uniform(4, 15), 1)))


def later_profile(user_seed: int) -> tuple[tuple[str, Any], ...]:
    """The user's draws for behaviours added after the first build, from the user's own seed (so adding them
    changed none of the first build's draws)."""
    own = random.Random(f"{user_seed}-profile")
    return (("gesture_flip_rate", round(own.uniform(0.0, 0.1), 3)),)


_PRODUCT = {"spec": TaskSpec(step_reward=PRODUCT_STEP_REWARD), "learner": tuple(PRODUCT_LEARNER.items())}
_SIX_BY_THREE = TaskSpec(grip_widths_mm=(30.0, 45.0, 60.0, 75.0, 90.0, 105.0), grip_stroke_mm=35.0,
                         object_sizes_mm=(40.0, 65.0, 95.0))
_INSTANT = (("gesture_delay_ticks", (0, 0)),)
_CLEAN = (("gesture_error_rate", 0.0), ("gesture_flip_rate", 0.0))

# A variant: the task (spec), AgentConfig overrides (learner) and UserProfile overrides (user, applied over
# each user's drawn profile) that all three agents of a user meet.
VARIANTS: dict[str, dict[str, Any]] = {
    "seed": {},
    "qlearning": {"learner": (("q_learning", True),)},
    "softmax": {"learner": (("policy", "softmax"), ("temperature", 0.05))},
    # The seed's all-zero reward with γ = 1 gives no reason to finish: the same agents with a completion
    # reward and discounting, to see how much of the wandering that explains.
    "shaped": {"spec": TaskSpec(completion_reward=1.0), "learner": (("gamma", 0.9),)},
    "6x3": {"spec": _SIX_BY_THREE},
    # The product learner (gripdrive.learner.product) and the product's step cost.
    "product": _PRODUCT,
    # The gesture's delay x its errors, for the product learner: each alone, and neither.
    "product-instant": {**_PRODUCT, "user": _INSTANT},
    "product-clean": {**_PRODUCT, "user": _CLEAN},
    "product-instant-clean": {**_PRODUCT, "user": _INSTANT + _CLEAN + (("dropout_rate", 0.0),)},
    # 6 grips x 3 objects with a slow, error-prone user.
    # The product learner starting from a prior: a learner of the same kind carried through other simulated
    # users (held out: drawn from another seed, see train_priors) — what a new user's hand could ship with.
    "product-prior": {**_PRODUCT, "prior": True},
    "product-6x3-slow": {"spec": replace(_SIX_BY_THREE, step_reward=PRODUCT_STEP_REWARD),
                         "learner": _PRODUCT["learner"],
                         "user": (("gesture_delay_ticks", (4, 6)), ("press_delay_ticks", (7, 9)),
                                  ("gesture_error_rate", 0.1))},
}
DEFAULT_VARIANTS = ("seed", "qlearning", "softmax", "shaped", "6x3", "product", "product-6x3-slow")


def variant_spec(variant: str, overrides: Overrides = Overrides()) -> TaskSpec:
    return overrides.spec(VARIANTS[variant].get("spec", TaskSpec()))


PRIOR_SEED_OFFSET = 1_000_003  # the prior's users come from seed + this: none of the study's own users
PRIOR_USERS = 30


def prior_variants(variants: tuple[str, ...]) -> list[str]:
    return [v for v in variants if VARIANTS[v].get("prior")]


def train_priors(variant: str, out_dir: Path, seed: int = 0, users: int = PRIOR_USERS, episodes: int = 15,
                 arm: str = "kinematic", overrides: Overrides = Overrides()) -> dict[str, str]:
    """For each feature set, one learner carried through ``users`` held-out simulated users of ``variant``
    (their blocks one after another), saved under ``out_dir``: agent → file."""
    from ...learner import save
    from .blocks import train_on

    out_dir.mkdir(parents=True, exist_ok=True)
    held_out = study_blocks(users, seed + PRIOR_SEED_OFFSET, episodes, arm, (variant,), overrides)
    files = {}
    for agent in AGENTS:
        learner = train_on([b for b in held_out if b.agent == agent])
        files[agent] = str(save(learner, out_dir / f"prior_{agent}.npz"))
    return files


def study_blocks(users: int, seed: int = 0, episodes: int = 15, arm: str = "kinematic",
                 variants: tuple[str, ...] = DEFAULT_VARIANTS, overrides: Overrides = Overrides(),
                 priors: dict[str, dict[str, str]] | None = None) -> list[Block]:
    """``priors``: variant → agent → learner file, for the variants that start from a prior."""
    rng = random.Random(seed)
    blocks = []
    for u in range(users):
        profile = random_profile(rng)
        user_seed = rng.randrange(2**31)
        profile += later_profile(user_seed)
        for v in variants:
            spec = variant_spec(v, overrides)
            vrng = random.Random(f"{user_seed}-{v}")  # str seeds hash with SHA-512: stable across runs
            pref = _preference(spec, vrng)
            objects = tuple(vrng.randrange(spec.n_objects) for _ in range(episodes))
            for agent in AGENTS:
                start_from = (priors or {}).get(v, {}).get(agent)
                if VARIANTS[v].get("prior") and start_from is None and priors is not None:
                    raise ValueError(f"variant {v} needs a prior for {agent}")
                blocks.append(Block(agent, objects, pref, seed=user_seed, study="study", variant=v, user=u,
                                    spec=spec, learner=VARIANTS[v].get("learner", ()) + overrides.learner,
                                    user_profile=profile + VARIANTS[v].get("user", ()) + overrides.user,
                                    arm=arm, start_from=start_from))
    return blocks


def study_summary(rows: list[dict[str, Any]], seed: int = 0,
                  optimum: Callable[[str], int] | None = None) -> dict[str, Any]:
    """Per variant: presses per user and their ratios (the seed's measure), and whether the hand does the
    job — completion and steps over the optimum late on, presses per approach, episodes until learned."""
    out: dict[str, Any] = {}
    for (variant,), vrows in sorted(group(rows, "variant").items()):
        per_user = group(vrows, "user", "agent")
        users = sorted({r["user"] for r in vrows})
        agents = [a for a in AGENTS if any((u, a) in per_user for u in users)]
        presses = {a: [total(per_user[(u, a)], "presses") for u in users] for a in agents}
        late_rows = {a: [[r for r in per_user[(u, a)] if 11 <= r["episode"] <= 15] for u in users] for a in agents}
        late = {a: [mean(rs, "steps") for rs in late_rows[a]] for a in agents}
        done = {a: [sum(r["outcome"] == "grasped" for r in rs) / len(rs) if rs else float("nan")
                    for rs in late_rows[a]] for a in agents}
        approaches = {a: [total(per_user[(u, a)], "approaches") for u in users] for a in agents}
        learned = {a: [_learned_at(per_user[(u, a)]) for u in users] for a in agents}
        n_episodes = max(r["episode"] for r in vrows)
        opt = optimum(variant) if optimum else vrows[0]["optimum_steps"]
        v: dict[str, Any] = {
            "users": len(users),
            "episodes": n_episodes,
            "seed": seed,
            "presses_per_user": {a: _ci(bootstrap_ci(presses[a], seed=seed)) for a in agents},
            "steps_per_episode_11_15": {a: _ci(bootstrap_ci(late[a], seed=seed)) for a in agents},
            "optimum_steps": opt,
            "steps_11_15_over_optimum": {a: round(float(np.nanmean(late[a])) / opt, 3) for a in agents},
            "completion_rate_11_15": {a: _ci(bootstrap_ci(done[a], seed=seed)) for a in agents},
            "presses_per_approach": {a: _ci(ratio_ci(presses[a], approaches[a], seed=seed)) for a in agents},
            # Users whose preference was never met count as n_episodes + 1 (a floor on the true figure).
            "episodes_to_learn": {a: _ci(bootstrap_ci([n_episodes + 1 if e is None else e for e in learned[a]],
                                                      seed=seed)) for a in agents},
            "learned_by_users": {a: round(sum(e is not None for e in learned[a]) / len(users), 3) for a in agents},
        }
        if {"siv", "nosiv"} <= set(agents):
            v["presses_siv_over_nosiv"] = _ci(ratio_ci(presses["siv"], presses["nosiv"], seed=seed))
        if {"siv", "baseline"} <= set(agents):
            v["presses_siv_over_baseline"] = _ci(ratio_ci(presses["siv"], presses["baseline"], seed=seed))
        out[variant] = v
    return out


def _learned_at(rows: list[dict[str, Any]]) -> int | None:
    ordered = sorted(rows, key=lambda r: r["episode"])
    return episodes_to_learn([preference_met(r["outcome"], r["correct"], r["presses"]) for r in ordered])


def _ci(t: tuple[float, float, float]) -> dict[str, Any]:
    return {"mean": round(t[0], 4), "ci95": [round(t[1], 4), round(t[2], 4)]}


def study_figures(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    figs = []
    for variant, s in summary.items():
        labels = list(AGENTS)
        p = s["presses_per_user"]
        caption = (f"variant {variant}, seed {s.get('seed', 0)}: {s['users']} users × "
                   f"{s.get('episodes', 15)} episodes per method; bars: 95 % bootstrap intervals")
        figs.append(output.bar_figure(out_dir / f"study_{variant}_presses.png",
                                      f"presses per user over {s.get('episodes', 15)} episodes ({variant})", labels,
                                      [p[a]["mean"] for a in labels], "presses", [tuple(p[a]["ci95"]) for a in labels],
                                      caption=caption))
        st = s["steps_per_episode_11_15"]
        figs.append(output.bar_figure(out_dir / f"study_{variant}_late_steps.png",
                                      f"steps per episode, episodes 11-15 ({variant})", labels,
                                      [st[a]["mean"] for a in labels], "steps", [tuple(st[a]["ci95"]) for a in labels],
                                      reference=s["optimum_steps"], caption=caption))
    return figs


# ----- preference drift ---------------------------------------------------------------------------------------
def drift_blocks(users: int, seed: int = 0, before: int = 15, after: int = 15, arm: str = "kinematic",
                 variants: tuple[str, ...] = ("seed", "product"), overrides: Overrides = Overrides()
                 ) -> list[Block]:
    """Per user and variant: an agent that learned preference A for ``before`` episodes meets preference B
    (``<variant>/drift``), and a fresh agent that meets B from the start (``<variant>/scratch``)."""
    from sim_devices.user import random_preference

    rng = random.Random(seed)
    blocks = []
    for u in range(users):
        user_seed = rng.randrange(2**31)
        for v in variants:
            spec = variant_spec(v, overrides)
            vrng = random.Random(f"{user_seed}-{v}")
            a = random_preference(spec, vrng)
            b = a
            while b == a and len(spec.feasible_grips(0)) > 1:
                b = random_preference(spec, vrng)
            objects = tuple(vrng.randrange(spec.n_objects) for _ in range(before + after))
            change = (("change_at_episode", before), ("changed_preference", b))
            learner = VARIANTS[v].get("learner", ()) + overrides.learner
            profile = VARIANTS[v].get("user", ()) + overrides.user
            for agent in AGENTS:
                blocks.append(Block(agent, objects, a, seed=user_seed, study="drift", variant=f"{v}/drift", user=u,
                                    spec=spec, learner=learner, user_profile=profile + change, arm=arm))
                blocks.append(Block(agent, objects[before:], b, seed=user_seed, study="drift",
                                    variant=f"{v}/scratch", user=u, spec=spec, learner=learner,
                                    user_profile=profile, arm=arm))
    return blocks


def drift_summary(rows: list[dict[str, Any]], before: int = 15, seed: int = 0) -> dict[str, Any]:
    by = group(rows, "variant", "user", "agent")
    users = sorted({r["user"] for r in rows})
    out: dict[str, Any] = {}
    for v in sorted({r["variant"].split("/")[0] for r in rows}):
        out[v] = {}
        for a in AGENTS:
            readapt = [total([r for r in by[(f"{v}/drift", u, a)] if r["episode"] > before], "presses")
                       for u in users]
            scratch = [total(by[(f"{v}/scratch", u, a)], "presses") for u in users]
            out[v][a] = {"presses_after_change": _ci(bootstrap_ci(readapt, seed=seed)),
                         "presses_from_scratch": _ci(bootstrap_ci(scratch, seed=seed)),
                         "readapt_over_scratch": _ci(ratio_ci(readapt, scratch, seed=seed))}
    return out


def drift_figure(summary: dict[str, Any], out_dir: Path, users: int | None = None, seed: int = 0) -> Path:
    labels = [f"{v}\n{a}" for v in summary for a in AGENTS]
    series = {"after a change": "presses_after_change", "from scratch": "presses_from_scratch"}
    who = f"{users} users" if users else "users"
    return output.grouped_figure(
        out_dir / "drift_presses.png", "presses to (re)learn preference B", labels,
        {name: [summary[v][a][key]["mean"] for v in summary for a in AGENTS] for name, key in series.items()},
        "presses over 15 episodes",
        errors={name: [tuple(summary[v][a][key]["ci95"]) for v in summary for a in AGENTS]
                for name, key in series.items()},
        caption=f"seed {seed}: {who} × (15 episodes of preference A, then 15 of B) per method; "
                "bars: 95 % bootstrap intervals")


Progress = Callable[[int, int, Block], None]


def run(blocks: list[Block], executor: str, progress: Progress | None = None, workers: int | None = None
        ) -> list[dict[str, Any]]:
    return run_blocks(blocks, executor=executor, workers=workers, progress=progress)
