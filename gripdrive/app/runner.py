"""``gripdrive run``: build the device, the user-side sources and the learner from settings; run the loop;
show progress; write the log; save the learner."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from contextlib import AsyncExitStack
from typing import Any

from ..clock import Clock, RealClock, VirtualClock, raise_priority
from ..config import Settings
from ..control import ControlLoop, EpisodeRecord, EpisodeSource, LoopObserver
from ..devices.base import Device, DeviceError
from ..learner import Learner, LearnerFileError, learner_class, load, remove_stale_temps
from ..sensing.base import ExplicitFeedback, GestureSensor
from ..sensing.registry import make_classifier
from ..task import Task
from .console import dumps, install_signal_handlers, now_iso, settings_dict
from .errors import EXIT_INTERRUPTED, RuntimeFailure, UsageError
from .metrics import episode_row, summarize
from .runlog import SCHEMA_VERSION, RunLog

log = logging.getLogger(__name__)

class Progress:
    """A line per episode on stdout and, on a terminal, a progress bar on stderr."""

    def __init__(self, total: int, task: Task, quiet: bool) -> None:
        self.total, self.task, self.quiet = total, task, quiet
        self.bar = sys.stderr.isatty() and not quiet
        self.presses = 0

    def episode(self, r: EpisodeRecord) -> None:
        self.presses += r.presses
        if self.quiet:
            return
        spec = self.task.spec
        grip = "-" if r.final_grip is None else str(r.final_grip + 1)
        wanted = "" if r.preferred_grip is None else f" (wanted {r.preferred_grip + 1})"
        size = spec.object_sizes_mm[r.object_class]
        if self.bar:
            sys.stderr.write("\r\x1b[K")
        print(f"episode {r.episode + 1:3d}/{self.total}  object {r.object_class + 1} ({size:.0f} mm)  "
              f"grip {grip}{wanted}  steps {r.steps:3d}  presses {r.presses}  {r.outcome}", flush=True)
        if self.bar:
            done = r.episode + 1
            filled = int(30 * done / self.total)
            sys.stderr.write(f"[{'#' * filled}{'.' * (30 - filled)}] {done}/{self.total} episodes, "
                             f"{self.presses} presses")
            sys.stderr.flush()

    def close(self) -> None:
        if self.bar:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()


def summary_table(summary: dict[str, Any]) -> str:
    lines = ["", "episodes   presses/ep   steps/ep   wanted grip",
             "---------  -----------  ---------  -----------"]
    for b in summary["blocks"]:
        ok = "-" if b["correct_rate"] is None else f"{100 * b['correct_rate']:.0f} %"
        lines.append(f"{b['episodes']:>9}  {b['presses_per_episode']:11.2f}  {b['steps_per_episode']:9.1f}  {ok:>11}")
    t = summary.get("ticks", {})
    lines.append("")
    lines.append(f"total: {summary['episodes']} episodes, {summary['total_presses']} presses, "
                 f"{summary['total_steps']} steps, {summary['grasped']} grasped, {summary['truncated']} truncated, "
                 f"{summary['aborted']} aborted")
    learned = summary.get("episodes_to_learn")
    ppa = summary.get("presses_per_approach")
    lines.append(f"completed {100 * (summary.get('completion_rate') or 0):.0f} %, "
                 f"presses per approach {'-' if ppa is None else f'{ppa:.2f}'}, preference met "
                 + ("(unknown)" if summary.get("correct_rate") is None else
                    f"by episode {learned}" if learned else "not yet (3 good episodes in a row)"))
    if t:
        lines.append(f"ticks: {t['ticks']}, lateness p99 {t['lateness_ms']['p99']:.2f} ms, "
                     f"work p99 {t['work_ms']['p99']:.2f} ms, overruns {t['overruns']}")
    return "\n".join(lines)


class Run:
    def __init__(self, settings: Settings, args: argparse.Namespace) -> None:
        self.settings, self.args = settings, args
        self.task = Task(settings.task.spec())

    # ----- building -------------------------------------------------------------------------------------
    def make_agent(self) -> Learner:
        learner = self.settings.learner
        cls = learner_class(learner.kind)
        config = cls.config_from(self.task.spec.n_actions, learner.options(), self.args.seed)
        if self.args.load is None:
            made: Learner = cls(config)
            return made
        try:
            loaded: Learner = load(self.args.load, expect=config)
            return loaded
        except LearnerFileError as e:
            raise UsageError(str(e)) from None

    async def build(self, stack: AsyncExitStack, clock: Clock
                    ) -> tuple[Device, GestureSensor | None, ExplicitFeedback, EpisodeSource, list[LoopObserver]]:
        from . import wiring

        return await wiring.build(self.settings, self.args, self.task, clock, stack)

    # ----- running --------------------------------------------------------------------------------------
    def execute(self) -> int:
        try:
            return asyncio.run(self._main())
        except DeviceError as e:
            raise RuntimeFailure(f"device error: {e}") from None

    async def _main(self) -> int:
        args, settings = self.args, self.settings
        clock: Clock = VirtualClock() if args.fast else RealClock()
        if not args.fast and settings.loop.realtime_priority is not None:
            log.info("scheduling: %s", raise_priority(settings.loop.realtime_priority))
        agent = self.make_agent()
        if args.save is not None:
            remove_stale_temps(args.save)  # left by a run killed while saving
        runlog = RunLog(args.log)
        progress = Progress(args.episodes, self.task, quiet=args.json)
        run_id = f"{settings.learner.features}-seed{args.seed}"
        runlog.write({"type": "run", "schema": SCHEMA_VERSION, "run_id": run_id, "started": now_iso(),
                      "agent": settings.learner.features, "seed": args.seed, "device": args.device,
                      "sensor": args.sensor, "user": args.user, "settings": settings_dict(settings)})
        spec = self.task.spec

        def on_episode(r: EpisodeRecord) -> None:
            runlog.write({"type": "episode", "run_id": run_id, "agent": settings.learner.features,
                          **episode_row(r, spec)})
            runlog.flush()
            progress.episode(r)

        interrupted = False
        async with AsyncExitStack() as stack:
            stack.callback(runlog.close)
            device, sensor, feedback, source, observers = await self.build(stack, clock)
            runlog.started = True  # the device and the sensor are up: this run's log replaces an old one
            loop = ControlLoop(device, agent, self.task, sensor, feedback,
                               make_classifier(settings.classifier), clock, source,
                               rate_hz=settings.loop.rate_hz, checkpoint=args.save, on_episode=on_episode,
                               on_tick=runlog.write if settings.loop.log_ticks else None, observers=observers)
            main_task = asyncio.current_task()
            assert main_task is not None
            install_signal_handlers(asyncio.get_running_loop(), loop.request_stop, main_task)
            mode = "on a virtual clock" if args.fast else f"in real time at {settings.loop.rate_hz:g} Hz"
            print(f"gripdrive run: {settings.learner.features} agent, {args.device} device, {args.sensor} sensor, "
                  f"{mode}; Ctrl-C stops", file=sys.stderr, flush=True)
            try:
                records = await loop.run(args.episodes)
            except asyncio.CancelledError:
                records, interrupted = loop.records, True
            finally:
                progress.close()
            interrupted = interrupted or loop.stopping
            summary = summarize(records)
            summary["ticks"] = loop.stats.summary()
            if sensor is not None:
                summary["sensor"] = sensor.health()
            summary.update({"agent": settings.learner.features, "seed": args.seed, "device": args.device,
                            "interrupted": interrupted, "saved": str(args.save) if args.save else None})
            runlog.write({"type": "summary", **summary})
        if args.json:
            print(dumps(summary))
        else:
            print(summary_table(summary))
            if args.save:
                print(f"learner saved to {args.save}")
        return EXIT_INTERRUPTED if interrupted else 0


__all__ = ["Run", "summary_table"]
