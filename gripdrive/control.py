"""The asyncio control loop: each tick observe → learn → act, on absolute deadlines.

Tick k is due at ``t0 + k * period``. A tick reads the device state, the latest gesture (classified) and the
presses since the last tick, gives the learner one step, and sends exactly one device command. A tick that
overruns its slot is counted and the grid is kept: missed slots are skipped, never run as a burst.

Shutdown (a stop request, SIGINT/SIGTERM in the CLI, or an error): motion is stopped, the device
deactivated, and — at the end or on a requested stop — the learner saved atomically. On an error the checkpoint of the
last finished episode is left as it is, so a crash never loses or tears it.

A device error during a tick (timeout, lost link, fault) puts the loop in recovery: motion is stopped, the
episode is abandoned (the learner is not trained on it), and each later tick probes the device until it
answers without a fault, re-activates it and starts a new episode — or gives up after ``recover_s``.
"""

from __future__ import annotations

import asyncio
import logging
import math
import random
import time
from array import array
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from .clock import Clock
from .devices.base import Command, CommandKind, Device, DeviceError, DeviceFault, DeviceState, Lifecycle
from .episode import EpisodeTracker, action_command
from .learner import Learner, save
from .sensing.base import ExplicitFeedback, GestureClassifier, GestureSensor
from .task import Task

log = logging.getLogger(__name__)

RECENT_RECORDS = 1000  # episode records a loop keeps (ControlLoop.records)


class EpisodeSource(Protocol):
    """Says which object the next episode is about (and puts it there, in a simulation)."""

    def begin(self, episode: int) -> int: ...

    def preferred_grip(self, object_class: int) -> int | None: ...


class FixedObjects:
    """Object classes in a seeded random order; no knowledge of the user's preference (a real hand)."""

    def __init__(self, n_objects: int, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.n_objects = n_objects

    def begin(self, episode: int) -> int:
        return self.rng.randrange(self.n_objects)

    def preferred_grip(self, object_class: int) -> int | None:
        return None


@dataclass
class EpisodeRecord:
    episode: int
    object_class: int
    preferred_grip: int | None
    final_grip: int | None
    steps: int
    presses: int
    reward: float
    outcome: str  # "grasped" | "truncated" | "aborted"
    approaches: int = 0  # times the arm set off from the station toward the object

    @property
    def correct(self) -> bool | None:
        if self.preferred_grip is None or self.outcome != "grasped":
            return None
        return self.final_grip == self.preferred_grip


class Histogram:
    """Counts of non-negative durations in log-spaced bins (100 a decade, 0.1 µs to 100 s: 2.3 % wide), plus
    the exact maximum: percentiles over a run of any length in fixed memory (7 KiB)."""

    LOW_S, PER_DECADE, DECADES = 1e-7, 100, 9

    def __init__(self) -> None:
        self.counts = array("Q", bytes(8 * (self.PER_DECADE * self.DECADES + 2)))  # + under- and overflow
        self.n = 0
        self.max = 0.0

    def add(self, x: float) -> None:
        self.n += 1
        self.max = max(self.max, x)
        if x < self.LOW_S:
            self.counts[0] += 1  # below 0.1 µs: reported as 0
            return
        i = 1 + int(math.log10(x / self.LOW_S) * self.PER_DECADE)
        self.counts[min(i, len(self.counts) - 1)] += 1

    def percentile(self, q: float) -> float:
        """The upper edge of the bin holding the q-quantile (never above the maximum seen)."""
        if not self.n:
            return 0.0
        rank, seen = q * (self.n - 1), 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen > rank:
                return 0.0 if i == 0 else min(self.max, self.LOW_S * 10 ** (i / self.PER_DECADE))
        return self.max


@dataclass
class TickStats:
    """Lateness (wake − deadline) and work time per tick, in seconds; overruns and skipped slots. Percentiles
    come from fixed-size histograms (a day-long run stays flat); the newest ``keep`` raw samples are kept for
    whoever wants them in order (a benchmark), none by default."""

    overruns: int = 0
    skipped_slots: int = 0
    keep: int = 0
    count: int = 0
    lateness_hist: Histogram = field(default_factory=Histogram)
    work_hist: Histogram = field(default_factory=Histogram)
    lateness: deque[float] = field(default_factory=deque)
    work: deque[float] = field(default_factory=deque)

    def __post_init__(self) -> None:
        self.lateness, self.work = deque(maxlen=self.keep), deque(maxlen=self.keep)

    def add(self, lateness_s: float, work_s: float) -> None:
        self.count += 1
        self.lateness_hist.add(max(lateness_s, 0.0))
        self.work_hist.add(max(work_s, 0.0))
        if self.keep:
            self.lateness.append(lateness_s)
            self.work.append(work_s)

    @property
    def ticks(self) -> int:
        return self.count

    def summary(self) -> dict[str, Any]:
        ms = 1e3

        def figures(h: Histogram) -> dict[str, float]:
            return {"p50": round(h.percentile(0.5) * ms, 3), "p99": round(h.percentile(0.99) * ms, 3),
                    "max": round(h.max * ms, 3)}

        return {"ticks": self.ticks, "lateness_ms": figures(self.lateness_hist), "work_ms": figures(self.work_hist),
                "overruns": self.overruns, "skipped_slots": self.skipped_slots}


class LoopObserver(Protocol):
    """Sees the device state after each tick's command (the simulated user watches the hand this way)."""

    def after_command(self, state: DeviceState, tick: int) -> None: ...


class ControlLoop:
    """The 10 Hz loop (see the module docstring): ``run(n)`` drives ``device`` for ``n`` episodes, one
    observe → learn → act per tick, and returns the episode records. ``sensor`` (None: no gesture) is read
    through ``classifier``; ``feedback`` gives the presses; ``episodes`` says which object comes next;
    ``checkpoint`` is saved atomically after every finished episode and at a clean end; ``observers`` see the
    hand after each command (the simulated user watches this way). Raises DeviceError when the device does not
    recover within ``recover_s`` seconds of real time."""

    def __init__(self, device: Device, agent: Learner, task: Task, sensor: GestureSensor | None,
                 feedback: ExplicitFeedback, classifier: GestureClassifier, clock: Clock,
                 episodes: EpisodeSource, rate_hz: float = 10.0, checkpoint: Path | None = None,
                 on_episode: Callable[[EpisodeRecord], None] | None = None,
                 on_tick: Callable[[dict[str, Any]], None] | None = None,
                 observers: Sequence[LoopObserver] = (), recover_s: float = 10.0,
                 keep_records: int | None = RECENT_RECORDS) -> None:
        self.device, self.agent, self.task = device, agent, task
        self.sensor, self.feedback, self.classifier = sensor, feedback, classifier
        self.clock, self.source = clock, episodes
        self.period = 1.0 / rate_hz
        self.checkpoint = checkpoint
        self.on_episode, self.on_tick = on_episode, on_tick
        self.observers = list(observers)
        self.recover_s = recover_s
        self.tracker = EpisodeTracker(task)
        self.stats = TickStats()
        # The newest episode records (all of them with keep_records=None): a day-long run must not grow per
        # episode; whoever needs every record takes it from on_episode as it comes.
        self.records: deque[EpisodeRecord] = deque(maxlen=keep_records)
        self.episodes_done = 0
        self.tick_index = 0
        self._stop = asyncio.Event()
        self._episode = 0
        self._in_episode = False
        self._agent_in_episode = False  # the learner has an episode open (not while learning is paused)
        self.learning = True
        self._recovering_since: float | None = None
        self._preferred: int | None = None
        self.commands_sent = 0
        self._nonfinite_reported = 0

    # ----- control ----------------------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Finish the current tick, then shut down cleanly (save, stop, deactivate)."""
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    async def run(self, n_episodes: int) -> list[EpisodeRecord]:
        """Run until ``n_episodes`` episodes ended or a stop was requested; returns the newest records (see
        ``keep_records``). Raises on a tick error (after stopping the device) and on an unrecoverable device."""
        clean = False
        try:
            if self.device.lifecycle is Lifecycle.UNCONFIGURED:
                await self.device.connect()
            if self.device.lifecycle is not Lifecycle.ACTIVE:
                await self.device.activate()
            t0 = self.clock.now()
            k = 0
            while self.episodes_done < n_episodes and not self._stop.is_set():
                deadline = t0 + k * self.period
                await self.clock.sleep_until(deadline)
                woke = self.clock.now()
                started = time.perf_counter()
                await self.tick(woke)
                work = time.perf_counter() - started
                self.stats.add(woke - deadline, work)
                end = self.clock.now()
                next_k = k + 1
                if end > t0 + next_k * self.period:  # overran into the next slot: skip, keep the grid
                    self.stats.overruns += 1
                    later = math.floor((end - t0) / self.period) + 1
                    self.stats.skipped_slots += later - next_k
                    next_k = later
                k = next_k
            clean = True
        finally:
            await self._shutdown(save_agent=clean or self._stop.is_set())
        return list(self.records)

    async def _shutdown(self, save_agent: bool) -> None:
        try:
            if self.device.lifecycle is Lifecycle.ACTIVE:
                await self.device.deactivate()  # sends stop first
        except DeviceError as e:
            log.warning("could not stop the device cleanly: %s", e)
        if save_agent and self.checkpoint is not None:
            self._save()

    def _save(self) -> None:
        assert self.checkpoint is not None
        save(self.agent, self.checkpoint)

    # ----- one tick -------------------------------------------------------------------------------------
    async def tick(self, now: float) -> None:
        self.tick_index += 1
        if self._recovering_since is not None:
            await self._try_recover()
            return
        try:
            await self._tick(now)
        except DeviceError as e:
            log.warning("device error in tick %d: %s; stopping and recovering", self.tick_index, e)
            await self._enter_recovery()

    async def _tick(self, now: float) -> None:
        state = await self.device.read_state()
        if state.faulted:
            raise DeviceFault(state.faults)
        presses = self.feedback.drain()
        command: Command
        action: int | None = None
        reward = 0.0
        starting = not self._in_episode
        if starting:
            # The object is placed before the hand is read, so the first state shows the user's hand as it
            # is now, not the verdict the user gave at the end of the last episode.
            obj = self.source.begin(self._episode)
            self._preferred = self.source.preferred_grip(obj)
        hand = self.classifier.classify(self.sensor.latest() if self.sensor else None, now)
        if starting:
            # Presses before the episode began are about the last one's home run: not this episode's.
            first, mask = self.tracker.start(obj, int(hand))
            action = self._decide(None, first, mask)
            self._in_episode = True
            command = action_command(self.task, action)
        else:
            seen = self.tracker.observe(state, len(presses), int(hand))
            reward = seen.reward
            if seen.terminal or seen.truncated:
                if self._agent_in_episode and seen.terminal:
                    self.agent.end(seen.reward)
                elif self._agent_in_episode:
                    self.agent.truncate(seen.reward, seen.obs, seen.mask)
                self._agent_in_episode = False
                self._finish_episode("grasped" if seen.terminal else "truncated")
                command = Command(CommandKind.HOME)
            else:
                action = self._decide(seen.reward, seen.obs, seen.mask)
                command = action_command(self.task, action)
        if self.agent.nonfinite_q > self._nonfinite_reported:
            self._nonfinite_reported = self.agent.nonfinite_q
            log.warning("the learner's values are not finite (NaN or infinite weights): acting at random among "
                        "the allowed actions; %d such decisions so far", self.agent.nonfinite_q)
        after = await self.device.command(command)
        self.commands_sent += 1
        if action is not None:
            self.tracker.acted()
        for obs in self.observers:
            obs.after_command(after, self.tick_index)
        if self.on_tick is not None:
            self.on_tick({"type": "tick", "tick": self.tick_index, "episode": self._episode, "t": round(now, 4),
                          "position": after.position, "phase": self.tracker.state.phase.value,
                          "grip": after.grip, "gesture": int(hand),
                          "presses": len(presses), "reward": reward,
                          "action": None if action is None else self.task.spec.action_name(action),
                          "command": command.kind.name})

    def _decide(self, reward: float | None, obs: dict[str, float], mask: list[bool]) -> int:
        """The learner's next action: learning (start, then step with the last reward), or — paused — its
        greedy choice without any update. Resuming mid-episode starts a fresh learning episode from here."""
        if not self.learning:
            if self._agent_in_episode:
                self.agent.abandon()  # what happens while paused is not learned from
                self._agent_in_episode = False
            return self.agent.greedy_action(obs, mask)
        if reward is None or not self._agent_in_episode:
            self._agent_in_episode = True
            return self.agent.start(obs, mask)
        return self.agent.step(reward, obs, mask)

    def pause_learning(self) -> None:
        """The hand keeps working with what was learned (greedy), and learns nothing until resumed."""
        self.learning = False

    def resume_learning(self) -> None:
        self.learning = True

    def _finish_episode(self, outcome: str) -> None:
        s = self.tracker.state
        record = EpisodeRecord(self._episode, s.object_class, self._preferred, s.grip, s.steps, s.presses,
                               self.tracker.total_reward, outcome, self.tracker.approaches)
        self.records.append(record)
        self.episodes_done += 1
        self._episode += 1
        self._in_episode = False
        if self.checkpoint is not None and outcome != "aborted":
            self._save()  # atomic: a crash later leaves this file whole
        if self.on_episode is not None:
            self.on_episode(record)

    # ----- recovery ---------------------------------------------------------------------------------------
    async def _enter_recovery(self) -> None:
        try:
            await self.device.stop()
        except DeviceError as e:
            log.warning("stop failed: %s", e)
        if self._in_episode:
            if self._agent_in_episode:
                self.agent.abandon()
            self._agent_in_episode = False
            self._finish_episode("aborted")
        # The hand recovers in real time, whatever the loop's clock (virtual under --fast): the window is
        # measured on the monotonic clock, or a fast run would give up in a fraction of a second.
        self._recovering_since = time.monotonic()

    async def _try_recover(self) -> None:
        assert self._recovering_since is not None
        waited = time.monotonic() - self._recovering_since
        if waited > self.recover_s:
            raise DeviceError(f"device did not recover within {self.recover_s:.1f} s")
        try:
            state = await self.device.read_state()
            if state.faulted:
                await self.device.clear_fault()
            if self.device.lifecycle is not Lifecycle.ACTIVE:
                await self.device.activate()
            await self.device.home()
        except DeviceError as e:
            log.debug("still recovering: %s", e)
            # On a virtual clock (--fast) ticks come back to back: pause in real time between probes, so a
            # lost hand is not hammered (and the supervisor, the link, get the CPU) while it comes back.
            await asyncio.sleep(0.02)
            return
        log.info("device recovered after %.2f s", waited)
        self._recovering_since = None
