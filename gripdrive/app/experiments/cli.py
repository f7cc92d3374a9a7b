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
    common.add_argument("--seed", type=int, default=0, help="seed of every random source (default 0)")
    common.add_argument("--out", type=Path, help="output directory (default runs/<experiment>-seed<S>)")
    common.add_argument("--executor", choices=["local", "serial", "ray"], default="local",
                        help="local process pool (default), one process, or Ray (if installed)")
    common.add_argument("--quiet", action="store_true", help="no progress line")
    common.add_argument("--config", type=Path, metavar="FILE.toml",
                        help="settings applied to every block over its variant: the [task], [learner] and [user] "
                             "fields the file sets (other sections are refused)")
    common.add_argument("--workers", type=int, metavar="N", help="processes of the local pool (default: cores)")
    common.add_argument("--episodes", type=int, metavar="N", help="episodes per block (study: 15; drift: 15 before "
                                                                   "and 15 after the change)")
    common.add_argument("--json", action="store_true", help="print only the summary JSON on stdout")
    pp = esub.add_parser("paper", parents=[common], help="3 agents x 3 runs x 15 episodes, physics + simulated user")
    pp.add_argument("--arm", choices=["pybullet", "kinematic"], default="pybullet",
                    help="the simulated arm (default pybullet: the seed's protocol with physics)")
    ps = esub.add_parser("study", parents=[common], help="many simulated users, with 95%% bootstrap CIs")
    ps.add_argument("--users", type=int, default=100, help="simulated users per variant (default 100)")
    ps.add_argument("--variants", default=",".join(studies.DEFAULT_VARIANTS),
                    help="comma list of: " + ", ".join(studies.VARIANTS) + " (default: %(default)s)")
    ps.add_argument("--arm", choices=["pybullet", "kinematic"], default="kinematic",
                    help="the simulated arm (default kinematic: fast)")
    pd = esub.add_parser("drift", parents=[common], help="the user's preference changes at episode 15")
    pd.add_argument("--users", type=int, default=30, help="simulated users per variant (default 30)")
    pd.add_argument("--variants", default="seed,product", help="comma list of learner variants (default: %(default)s)")
    pd.add_argument("--arm", choices=["pybullet", "kinematic"], default="kinematic",
                    help="the simulated arm (default kinematic: fast)")
    p.set_defaults(func=cmd_experiment)


class LiveProgress:
    """A bar redrawn in place on a terminal; into a log or a pipe, only the last line (no carriage returns)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.terminal = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, block: Block) -> None:
        if self.quiet or not (self.terminal or done == total):
            return
        line = f"[{'#' * int(30 * done / total):<30}] {done}/{total} blocks ({time.perf_counter() - self.t0:.1f} s)"
        sys.stderr.write(("\r" if self.terminal else "") + line + ("\n" if done == total else ""))
        sys.stderr.flush()


def study_overrides(path: Path | None) -> studies.Overrides:
    """The [task], [learner] and [user] fields a config file sets, checked like any run's settings."""
    from ...config import ConfigError, load_settings

    if path is None:
        return studies.Overrides()
    settings = load_settings(path)
    extra = sorted(set(settings.model_fields_set) - {"task", "learner", "user"})
    if extra:
        raise ConfigError(f"{path}: [{extra[0]}] does not apply to an experiment (only task, learner, user)")

    def given(section: object) -> tuple[tuple[str, Any], ...]:
        fields = sorted(section.model_fields_set)  # type: ignore[attr-defined]
        return tuple((f, _frozen(getattr(section, f))) for f in fields)

    learner = given(settings.learner)
    if any(f == "features" for f, _ in learner):
        raise ConfigError(f"{path}: learner.features is what the study varies; leave it out")
    if any(f in ("preference", "changed_preference") for f, _ in given(settings.user)):
        raise ConfigError(f"{path}: user.preference is drawn per simulated user; leave it out")
    return studies.Overrides(task=given(settings.task), learner=learner, user=given(settings.user))


def _frozen(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _variants(text: str) -> tuple[str, ...]:
    from ..errors import UsageError

    variants = tuple(v.strip() for v in text.split(",") if v.strip())
    unknown = [v for v in variants if v not in studies.VARIANTS]
    if unknown or not variants:
        raise UsageError(f"--variants: unknown {', '.join(unknown)} (known: {', '.join(studies.VARIANTS)})"
                         if unknown else "--variants: name at least one")
    return variants


def cmd_experiment(args: argparse.Namespace) -> int:
    from ..errors import UsageError

    name = args.experiment
    for flag in ("users", "workers", "episodes"):
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            raise UsageError(f"--{flag} must be >= 1")
    overrides = study_overrides(args.config)
    out: Path = args.out or Path("runs") / f"{name}-seed{args.seed}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot create ({e.strerror})") from None
    progress = LiveProgress(args.quiet or args.json)
    t0 = time.perf_counter()
    summary: dict[str, Any]
    episodes = args.episodes or 15
    if name == "paper":
        rows = studies.run(studies.paper_blocks(args.seed, episodes=episodes, arm=args.arm, overrides=overrides),
                           args.executor, progress, args.workers)
        summary = studies.paper_summary(rows)
        figures = studies.paper_figures(rows, out, seed=args.seed)
    elif name == "study":
        variants = _variants(args.variants)
        # Priors first, from held-out users, for the variants that start from one (into OUT/priors/VARIANT/).
        priors = {v: studies.train_priors(v, out / "priors" / v, args.seed, episodes=episodes, arm=args.arm,
                                          overrides=overrides) for v in studies.prior_variants(variants)}
        blocks = studies.study_blocks(args.users, args.seed, episodes=episodes, arm=args.arm,
                                      variants=variants, overrides=overrides, priors=priors)
        rows = studies.run(blocks, args.executor, progress, args.workers)
        summary = studies.study_summary(rows, args.seed)
        figures = studies.study_figures(summary, out)
    else:
        blocks = studies.drift_blocks(args.users, args.seed, before=episodes, after=episodes, arm=args.arm,
                                      variants=_variants(args.variants), overrides=overrides)
        rows = studies.run(blocks, args.executor, progress, args.workers)
        summary = studies.drift_summary(rows, before=episodes, seed=args.seed)
        figures = [studies.drift_figure(summary, out, users=args.users, seed=args.seed)]
    wall = time.perf_counter() - t0
    ticks = sum(r["steps"] for r in rows)
    csv_path, json_path = output.write_rows(rows, out)
    summary["wall_s"] = round(wall, 2)
    summary["simulated_s"] = round(ticks * 0.1, 1)
    summary["ratio_to_real_time"] = round(ticks * 0.1 / wall, 1) if wall else None
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    if not args.json:
        print(f"wrote {csv_path}, {json_path}, {out / 'summary.json'} and {len(figures)} figures in {out}",
              file=sys.stderr)
    return 0
