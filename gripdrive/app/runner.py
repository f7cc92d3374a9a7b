"""``gripdrive run``: build the device, the user-side sources and the learner from settings; run the loop;
show progress; write the log; save the learner."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Callable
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
from .metrics import RunningSummary, episode_row
from .progress import Progress
from .runlog import SCHEMA_VERSION, RunLog

log = logging.getLogger(__name__)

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

    def _on_tick(self, runlog: RunLog, progress: Progress, view: Any) -> Callable[[dict[str, Any]], None] | None:
        """Each tick's record to the run log (with --log-ticks), the live line (a terminal, real time) and the
        clinician's page (with --view)."""
        sinks: list[Callable[[dict[str, Any]], None]] = [
            f for f, on in ((runlog.write, self.settings.loop.log_ticks), (progress.tick, progress.live)) if on]
        if view is not None:
            sinks.append(view.tick)
        if not sinks:
            return None
        if len(sinks) == 1:
            return sinks[0]

        def both(record: dict[str, Any]) -> None:
            for sink in sinks:
                sink(record)

        return both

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
        progress = Progress(args.episodes, self.task, quiet=args.json, live=not args.fast)
        run_id = f"{settings.learner.features}-seed{args.seed}"
        runlog.write({"type": "run", "schema": SCHEMA_VERSION, "run_id": run_id, "started": now_iso(),
                      "agent": settings.learner.features, "seed": args.seed, "device": args.device,
                      "sensor": args.sensor, "user": args.user, "settings": settings_dict(settings)})
        spec = self.task.spec

        running = RunningSummary()
        run_info = {"run_id": run_id, "agent": settings.learner.features, "seed": args.seed, "device": args.device,
                    "sensor": args.sensor, "user": args.user, "started": now_iso()}
        view_at = getattr(args, "view_at", None)
        view = None
        if view_at is not None:  # the clinician's page: fed every tick and episode, served once the run is up
            from .view.model import ViewModel

            view = ViewModel(self.task, run_info)

        def on_episode(r: EpisodeRecord) -> None:
            running.add(r)
            row = {"type": "episode", "run_id": run_id, "agent": settings.learner.features, **episode_row(r, spec)}
            runlog.write(row)
            runlog.flush()
            progress.episode(r)
            if view is not None:
                view.episode(row)

        interrupted = False
        async with AsyncExitStack() as stack:
            stack.callback(runlog.close)
            device, sensor, feedback, source, observers = await self.build(stack, clock)
            runlog.started = True  # the device and the sensor are up: this run's log replaces an old one
            loop = ControlLoop(device, agent, self.task, sensor, feedback,
                               make_classifier(settings.classifier), clock, source,
                               rate_hz=settings.loop.rate_hz, checkpoint=args.save, on_episode=on_episode,
                               on_tick=self._on_tick(runlog, progress, view), observers=observers)
            if view is not None and view_at is not None:
                from .view.live import serve_live_view

                await serve_live_view(view, view_at, stack, loop, device, sensor, agent, runlog)
            main_task = asyncio.current_task()
            assert main_task is not None
            install_signal_handlers(asyncio.get_running_loop(), loop.request_stop, main_task,
                                    before_message=progress.clear)
            mode = "on a virtual clock" if args.fast else f"in real time at {settings.loop.rate_hz:g} Hz"
            print(f"gripdrive run: {settings.learner.features} agent, {args.device} device, {args.sensor} sensor, "
                  f"{mode}; Ctrl-C stops", file=sys.stderr, flush=True)
            try:
                await loop.run(args.episodes)
            except asyncio.CancelledError:
                interrupted = True
            finally:
                progress.close()
            interrupted = interrupted or loop.stopping
            summary = running.result()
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
