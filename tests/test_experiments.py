import json
import subprocess
import sys

import pytest

from gripdrive.app.experiments import output, studies
from gripdrive.app.experiments.blocks import run_blocks
from gripdrive.app.experiments.stats import bootstrap_ci, ratio_ci


def small_paper(executor):
    blocks = studies.paper_blocks(seed=3, runs=2, episodes=3, arm="kinematic")
    return run_blocks(blocks, executor=executor)


def test_same_seed_gives_an_identical_csv_whatever_the_executor(tmp_path):
    a = output.write_rows(small_paper("serial"), tmp_path / "a")[0].read_bytes()
    b = output.write_rows(small_paper("local"), tmp_path / "b")[0].read_bytes()
    assert a == b and a.count(b"\n") == 1 + 2 * 3 * 3


def test_the_protocol_is_paired_and_its_order_shuffled():
    blocks = studies.paper_blocks(seed=1)
    assert len(blocks) == 9 and sorted(b.order for b in blocks) == list(range(1, 10))
    by_run = {}
    for b in blocks:
        by_run.setdefault(b.run, set()).add((b.objects, b.preference, b.seed))
    assert all(len(v) == 1 for v in by_run.values()), "every agent of a run meets the same user"
    assert [b.agent for b in blocks] != ["baseline", "siv", "nosiv"] * 3


def row(agent, run, episode, steps, presses, user=0, variant="seed"):
    return {"study": "t", "variant": variant, "user": user, "run": run, "agent": agent, "order": 0,
            "episode": episode, "object": 0, "object_size_mm": 40.0, "preferred_grip": 1, "final_grip": 1,
            "correct": True, "steps": steps, "presses": presses, "reward": -presses, "outcome": "grasped",
            "approaches": 1, "optimum_steps": 6}


def test_paper_metrics_on_a_hand_made_log(tmp_path):
    rows = [row(a, run, e, steps=10 * (i + 1), presses=i) for i, a in enumerate(studies.AGENTS)
            for run in (1, 2) for e in (1, 2)]
    s = studies.paper_summary(rows)
    assert s["baseline"]["total_steps"] == 40 and s["siv"]["total_presses"] == 4
    assert s["nosiv"]["total_reward"] == -8 and s["steps_per_run"]["siv"] == [20.0, 20.0]
    figs = studies.paper_figures(rows, tmp_path)
    assert len(figs) == 5 and all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figs)


def test_study_metrics_on_a_hand_made_log():
    rows = []
    for u in range(4):
        for e in range(1, 16):
            rows.append(row("baseline", 0, e, 6, 1 if e == 1 else 0, user=u))
            rows.append(row("siv", 0, e, 8, 1 if e <= 2 else 0, user=u))
            rows.append(row("nosiv", 0, e, 9, 1 if e <= 4 else 0, user=u))
    s = studies.study_summary(rows)["seed"]
    assert s["presses_siv_over_nosiv"]["mean"] == pytest.approx(0.5)
    assert s["presses_siv_over_baseline"]["mean"] == pytest.approx(2.0)
    assert s["steps_per_episode_11_15"]["baseline"]["mean"] == 6 and s["optimum_steps"] == 6


def test_bootstrap_interval_brackets_the_estimate_and_is_seeded():
    values = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    est, lo, hi = bootstrap_ci(values, seed=0)
    assert lo < est == 5.5 < hi and bootstrap_ci(values, seed=0) == (est, lo, hi)
    assert ratio_ci([2, 2, 2], [1, 1, 1])[0] == 2.0


def test_a_small_study_and_drift_run_from_the_cli(tmp_path):
    out = subprocess.run([sys.executable, "-m", "gripdrive", "experiment", "study", "--users", "3",
                          "--variants", "seed,6x3", "--out", str(tmp_path / "s"), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["seed"]["users"] == 3 and summary["6x3"]["optimum_steps"] == 6
    assert (tmp_path / "s" / "study_6x3_presses.png").exists()
    out = subprocess.run([sys.executable, "-m", "gripdrive", "experiment", "drift", "--users", "2",
                          "--out", str(tmp_path / "d"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    drift = json.loads(out.stdout)
    assert "readapt_over_scratch" in drift["seed"]["siv"] and "readapt_over_scratch" in drift["product"]["siv"]


def test_ray_gives_the_same_rows_as_the_local_pool():
    ray = pytest.importorskip("ray")  # a test extra: present wherever the test command installed it
    blocks = studies.paper_blocks(seed=5, runs=1, episodes=2, arm="kinematic")
    try:
        assert run_blocks(blocks, executor="ray") == run_blocks(blocks, executor="local")
    finally:
        ray.shutdown()


def test_a_prior_variant_trains_on_held_out_users_and_every_user_starts_from_a_copy(tmp_path):
    from gripdrive.app.experiments import studies
    from gripdrive.app.experiments.blocks import block_learner, run_blocks

    priors = {"product-prior": studies.train_priors("product-prior", tmp_path, users=2, episodes=3)}
    assert sorted(priors["product-prior"]) == ["baseline", "nosiv", "siv"]
    blocks = studies.study_blocks(2, 0, episodes=3, variants=("product-prior",), priors=priors)
    held_out = {b.seed for b in studies.study_blocks(2, studies.PRIOR_SEED_OFFSET, episodes=3,
                                                     variants=("product-prior",))}
    assert held_out.isdisjoint({b.seed for b in blocks}), "the prior never saw the study's users"
    siv = next(b for b in blocks if b.agent == "siv")
    a, b = block_learner(siv), block_learner(siv)
    assert a.weights.any() and (a.weights == b.weights).all(), "a copy of the trained prior, the same each time"
    assert run_blocks(blocks[:3], executor="serial") == run_blocks(blocks[:3], executor="serial")
    with pytest.raises(ValueError, match="needs a prior"):
        studies.study_blocks(1, 0, episodes=3, variants=("product-prior",), priors={})
