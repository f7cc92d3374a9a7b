"""``gripdrive experiment paper | study | drift``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from . import output, studies
from .blocks import Block


def add_parser(sub) -> None:  # type: ignore[no-untyped-def]
    p = sub.add_parser("experiment", help="the seed's protocol and studies with simulated users",
                       description="Reproduce the seed's experiment and extend it, with simulated users.")
    esub = p.add_subparsers(dest="experiment", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--seed", type=int, default=0)
    common.add_argument("--out", type=Path, help="output directory (default runs/<experiment>-seed<S>)")
    common.add_argument("--executor", choices=["local", "serial", "ray"], default="local",
                        help="local process pool (default), one process, or Ray (if installed)")
    common.add_argument("--quiet", action="store_true", help="no progress line")
    pp = esub.add_parser("paper", parents=[common], help="3 agents x 3 runs x 15 episodes, physics + simulated user")
    pp.add_argument("--arm", choices=["pybullet", "kinematic"], default="pybullet")
    ps = esub.add_parser("study", parents=[common], help="many simulated users, with 95%% bootstrap CIs")
    ps.add_argument("--users", type=int, default=100)
    ps.add_argument("--variants", default="seed,qlearning,softmax,shaped,6x3",
                    help="comma list of: seed, qlearning, softmax, shaped (completion reward 1, gamma 0.9), "
                         "6x3 (6 grips x 3 objects)")
    ps.add_argument("--arm", choices=["pybullet", "kinematic"], default="kinematic")
    pd = esub.add_parser("drift", parents=[common], help="the user's preference changes at episode 15")
    pd.add_argument("--users", type=int, default=30)
    pd.add_argument("--arm", choices=["pybullet", "kinematic"], default="kinematic")
    p.set_defaults(func=cmd_experiment)


class LiveProgress:
    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, block: Block) -> None:
        if self.quiet:
            return
        end = "\n" if done == total else ""
        sys.stderr.write(f"\r[{'#' * int(30 * done / total):<30}] {done}/{total} blocks "
                         f"({time.perf_counter() - self.t0:.1f} s){end}")
        sys.stderr.flush()


def cmd_experiment(args: argparse.Namespace) -> int:
    from ..cli import UsageError

    name = args.experiment
    out: Path = args.out or Path("runs") / f"{name}-seed{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    progress = LiveProgress(args.quiet)
    t0 = time.perf_counter()
    summary: dict[str, Any]
    if name == "paper":
        rows = studies.run(studies.paper_blocks(args.seed, arm=args.arm), args.executor, progress)
        summary = studies.paper_summary(rows)
        figures = studies.paper_figures(rows, out)
    elif name == "study":
        variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        unknown = [v for v in variants if v not in studies.VARIANTS]
        if unknown or args.users < 1:
            raise UsageError(f"--variants: unknown {unknown}" if unknown else "--users must be >= 1")
        rows = studies.run(studies.study_blocks(args.users, args.seed, arm=args.arm, variants=variants),
                           args.executor, progress)
        summary = studies.study_summary(rows, args.seed)
        figures = studies.study_figures(summary, out)
    else:
        if args.users < 1:
            raise UsageError("--users must be >= 1")
        rows = studies.run(studies.drift_blocks(args.users, args.seed, arm=args.arm), args.executor, progress)
        summary = studies.drift_summary(rows, seed=args.seed)
        figures = [studies.drift_figure(summary, out)]
    wall = time.perf_counter() - t0
    ticks = sum(r["steps"] for r in rows)
    csv_path, json_path = output.write_rows(rows, out)
    summary["wall_s"] = round(wall, 2)
    summary["simulated_s"] = round(ticks * 0.1, 1)
    summary["ratio_to_real_time"] = round(ticks * 0.1 / wall, 1) if wall else None
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    print(f"wrote {csv_path}, {json_path}, {out / 'summary.json'} and {len(figures)} figures in {out}",
          file=sys.stderr)
    return 0
