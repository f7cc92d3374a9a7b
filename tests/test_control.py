import json
import subprocess
import sys
from pathlib import Path

import pytest

from gripdrive.clock import VirtualClock
from gripdrive.control import ControlLoop
from gripdrive.devices.base import CommandKind, DeviceError, Lifecycle
from gripdrive.learner import AgentConfig, SarsaAgent, load, save
from gripdrive.sensing import RollClassifier
from gripdrive.task import Task, TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches


def build(tmp_path, clock=None, device_cls=SimArmDevice, **loop_kw):
    spec = TaskSpec()
    task = Task(spec)
    clock = clock or VirtualClock()
    user = SimulatedUser(spec, UserProfile(), preference=(1, 3), seed=1, clock=clock.now)
    device = device_cls(spec, backend="kinematic")
    agent = SarsaAgent(AgentConfig(n_actions=spec.n_actions, features="siv", seed=2))
    loop = ControlLoop(device, agent, task, user, user, RollClassifier(), clock,
                       SimEpisodes(device.place_object, user, spec.n_objects, seed=3),
                       checkpoint=tmp_path / "agent.npz", observers=[UserWatches(user)], **loop_kw)
    return loop, device, agent, user


async def test_each_tick_observes_then_learns_then_acts_exactly_once(tmp_path):
    loop, device, agent, user = build(tmp_path)
    events = []
    orig_read, orig_cmd = device.read_state, device.command
    orig_step, orig_start, orig_end = agent.step, agent.start, agent.end

    async def read_state():
        events.append(("observe", loop.tick_index))
        return await orig_read()

    async def command(cmd):
        events.append(("act", loop.tick_index))
        return await orig_cmd(cmd)

    def learn(fn):
        def wrapped(*a, **kw):
            events.append(("learn", loop.tick_index))
            return fn(*a, **kw)
        return wrapped

    in_tick = [False]
    orig_tick = loop.tick

    async def tick(now):
        in_tick[0] = True
        try:
            await orig_tick(now)
        finally:
            in_tick[0] = False

    async def read_state_in_tick():
        return await (read_state() if in_tick[0] else orig_read())

    async def command_in_tick(cmd):
        return await (command(cmd) if in_tick[0] else orig_cmd(cmd))

    loop.tick = tick
    device.read_state, device.command = read_state_in_tick, command_in_tick
    agent.step, agent.start, agent.end = learn(orig_step), learn(orig_start), learn(orig_end)
    await loop.run(3)
    ticks = sorted({t for _, t in events})
    for t in ticks:
        kinds = [k for k, tt in events if tt == t]
        assert kinds[0] == "observe" and kinds[-1] == "act", kinds
        assert kinds.count("act") == 1, f"tick {t}: {kinds}"
        assert kinds.count("learn") <= 1
    assert len(loop.records) == 3


async def test_virtual_clock_ticks_on_the_grid(tmp_path):
    clock = VirtualClock()
    loop, *_ = build(tmp_path, clock=clock)
    stamps = []
    loop.on_tick = lambda rec: stamps.append(rec["t"])
    await loop.run(2)
    assert stamps == [round(0.1 * k, 4) for k in range(len(stamps))]
    assert loop.stats.summary()["lateness_ms"]["max"] == 0.0


async def test_shutdown_saves_the_checkpoint_and_stops_the_device(tmp_path):
    loop, device, agent, _ = build(tmp_path)
    sent = []
    orig = device.command

    async def command(cmd):
        sent.append(cmd.kind)
        if len(sent) == 25:
            loop.request_stop()
        return await orig(cmd)

    device.command = command
    await loop.run(1000)
    assert loop.stopping
    assert sent[-1] is CommandKind.STOP, "the last command is a stop"
    assert device.lifecycle is Lifecycle.INACTIVE
    saved = load(tmp_path / "agent.npz")
    assert saved.steps == agent.steps


async def test_an_exception_in_a_tick_leaves_the_device_stopped_and_the_checkpoint_loadable(tmp_path):
    loop, device, agent, _ = build(tmp_path)
    save(agent, tmp_path / "agent.npz")
    sent = []
    orig = device.command
    orig_step = agent.step
    calls = [0]

    def exploding_step(*a, **kw):
        calls[0] += 1
        if calls[0] == 40:
            raise ZeroDivisionError("bug in a tick")
        return orig_step(*a, **kw)

    async def command(cmd):
        sent.append(cmd.kind)
        return await orig(cmd)

    agent.step = exploding_step
    device.command = command
    with pytest.raises(ZeroDivisionError):
        await loop.run(1000)
    assert sent[-1] is CommandKind.STOP and device.lifecycle is Lifecycle.INACTIVE
    load(tmp_path / "agent.npz")  # intact: the last episode's checkpoint (or the initial one)


async def test_overruns_are_counted_and_the_grid_is_kept(tmp_path):
    clock = VirtualClock()
    loop, device, *_ = build(tmp_path, clock=clock)
    orig = device.command
    n = [0]
    wakes = []

    async def slow_command(cmd):
        n[0] += 1
        wakes.append(clock.now())
        if n[0] == 5:
            clock._t += 0.35  # this tick's work takes 3.5 periods
        return await orig(cmd)

    device.command = slow_command
    await loop.run(1)
    assert loop.stats.overruns == 1 and loop.stats.skipped_slots == 3
    assert wakes[5] == pytest.approx(wakes[4] + 0.4), "next tick on the grid, no catch-up burst"
    assert all(b - a == pytest.approx(0.1) for a, b in zip(wakes[5:-1], wakes[6:-1], strict=False))


async def test_a_lost_device_is_stopped_and_recovered(tmp_path):
    loop, device, agent, _ = build(tmp_path)
    orig = device.read_state
    n = [0]

    async def flaky_read():
        n[0] += 1
        if 20 <= n[0] < 25:
            raise DeviceError("link down")
        return await orig()

    device.read_state = flaky_read
    records = await loop.run(4)
    assert [r.outcome for r in records].count("aborted") == 1
    assert len(records) == 4


async def test_recovery_waits_in_real_time_even_on_a_virtual_clock(tmp_path):
    """--fast runs on a virtual clock; a hand that needs 0.3 s of real time to come back must get it."""
    import time

    loop, device, _, _ = build(tmp_path, recover_s=2.0)  # VirtualClock: ticks take no real time
    orig = device.read_state
    down_until = [None]
    n = [0]

    async def slow_to_return():
        n[0] += 1
        if n[0] == 20:
            down_until[0] = time.monotonic() + 0.3
        if down_until[0] is not None and time.monotonic() < down_until[0]:
            raise DeviceError("link down")
        return await orig()

    device.read_state = slow_to_return
    records = await loop.run(3)
    assert len(records) == 3 and [r.outcome for r in records].count("aborted") == 1


def run_cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "gripdrive", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_cli_fast_run_exits_0_with_a_json_summary(tmp_path):
    log = tmp_path / "run.jsonl"
    out = run_cli("run", "--device", "sim", "--episodes", "3", "--fast", "--json", "--log", str(log),
                  "--save", str(tmp_path / "a.npz"))
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["episodes"] == 3 and summary["agent"] == "siv"
    kinds = [json.loads(line)["type"] for line in log.read_text().splitlines()]
    assert kinds[0] == "run" and kinds.count("episode") == 3 and kinds[-1] == "summary"
    load(tmp_path / "a.npz")


@pytest.mark.parametrize("args,needle", [
    (["run", "--episodes", "0"], "--episodes"),
    (["run", "--device", "toaster"], "--device"),
    (["run", "--fast", "--realtime"], "--realtime"),
    (["run", "--bogus"], "--bogus"),
    # Simulated presses would go to a real hand's ignored test port: refused, not lost.
    (["run", "--device", "can", "--interface", "virtual", "--channel", "x"], "--emulate"),
    (["run", "--device", "sim", "--test-port"], "--test-port"),
])
def test_bad_flags_exit_2_with_one_line(args, needle):
    out = run_cli(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr


def test_bad_config_exits_2_with_one_line_naming_the_field(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[learner]\nepsilon = 7\n")
    out = run_cli("run", "--fast", "--episodes", "1", "--config", str(cfg))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "learner.epsilon" in lines[0]


def test_corrupt_load_file_exits_2(tmp_path):
    bad = tmp_path / "a.npz"
    bad.write_bytes(b"garbage")
    out = run_cli("run", "--fast", "--episodes", "1", "--load", str(bad))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("signame", ["SIGINT", "SIGHUP"])  # SIGHUP: the ssh connection dropped
def test_ctrl_c_on_a_realtime_run_stops_saves_and_exits_130(tmp_path, signame):
    import signal
    import time

    ckpt = tmp_path / "agent.npz"
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "run", "--arm", "kinematic", "--episodes", "1000",
                             "--save", str(ckpt), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    for _ in range(50):  # until the run is live and its signal handlers installed
        if "Ctrl-C stops" in proc.stderr.readline():
            break
    time.sleep(1.0)  # some real-time ticks at 10 Hz
    proc.send_signal(getattr(signal, signame))
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    summary = json.loads(out)
    assert summary["interrupted"] is True and summary["ticks"]["ticks"] > 0
    assert load(ckpt).steps > 0, "the learner was saved at the stop"


def test_a_summary_of_no_episodes_is_empty_not_an_error():
    from gripdrive.app.metrics import summarize

    s = summarize([])
    assert s["episodes"] == 0 and s["blocks"] == [] and s["correct_rate"] is None


def test_presses_in_an_aborted_episode_count_in_the_total():
    from gripdrive.app.metrics import summarize
    from gripdrive.control import EpisodeRecord

    records = [EpisodeRecord(0, 0, 1, 1, 6, 0, 0.0, "grasped", 1), EpisodeRecord(1, 0, 1, 1, 9, 2, -2.0, "aborted", 1)]
    s = summarize(records)
    assert s["total_presses"] == 2 and s["aborted"] == 1 and s["total_steps"] == 6


@pytest.mark.parametrize("flag", ["--features", "--agent"])  # --agent: the deprecated old name
def test_features_flag_and_its_old_name_choose_the_feature_set(flag):
    out = run_cli("run", "--arm", "kinematic", flag, "baseline", "--fast", "--episodes", "1", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["agent"] == "baseline"


@pytest.mark.parametrize("flags,needle,code", [
    (["--save", "/nonexistent-dir/w.npz"], "--save /nonexistent-dir/w.npz: no directory", 2),
    (["--log", "/nonexistent-dir/run.jsonl"], "--log", 2),
    (["--save", "."], "is a directory", 2),
    (["--sensor", "serial", "--serial-port", "/dev/ttyNOPE"], "--serial-port /dev/ttyNOPE: no such device", 2),
    (["--sensor", "leap", "--leap-url", "not a url"], "sensor.leap_url", 2),
    (["--sensor", "leap", "--leap-url", "ws://127.0.0.1:9/v6.json"], "no Leap service", 1),
])
def test_a_bad_path_or_an_unreachable_sensor_is_found_before_the_first_tick(tmp_path, flags, needle, code):
    """One line, the exit code, and nothing driven: the checkpoint named alongside is never written."""
    ckpt = tmp_path / "w.npz"
    extra = [] if "--save" in flags else ["--save", str(ckpt)]
    out = run_cli("run", "--arm", "kinematic", "--episodes", "2", *extra, *flags)
    assert out.returncode == code, out.stderr
    assert needle in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert not ckpt.exists(), "no episode was driven"


def test_a_learner_file_with_non_finite_weights_is_refused_at_load(tmp_path):
    agent = SarsaAgent(AgentConfig(n_actions=6, features="siv"))
    agent.weights[0, 0] = float("nan")
    bad = save(agent, tmp_path / "nan.npz")
    out = run_cli("run", "--fast", "--episodes", "1", "--config", str(Path(__file__).parent.parent / "docs" /
                                                                        "seed.toml"), "--load", str(bad))
    assert out.returncode == 2 and "not all finite" in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_an_unreachable_hand_leaves_an_existing_log_as_it_was(tmp_path):
    log = tmp_path / "old.jsonl"
    log.write_text('{"type":"run"}\n{"type":"episode"}\n')
    out = run_cli("run", "--device", "can", "--interface", "virtual", "--channel", "nobody-here", "--test-port",
                  "--episodes", "1", "--log", str(log), timeout=60)
    assert out.returncode == 1 and len(out.stderr.strip().splitlines()) <= 2, out.stderr
    assert log.read_text() == '{"type":"run"}\n{"type":"episode"}\n'
    assert not list(tmp_path.glob(".*.partial")), "no partial log left behind"


def test_what_killed_runs_left_behind_is_cleaned_at_the_next_start(tmp_path):
    ckpt, log = tmp_path / "w.npz", tmp_path / "run.jsonl"
    stale_save = tmp_path / ".w.npz.abc123.tmp"
    stale_log = tmp_path / ".run.jsonl.999999999.partial"  # a pid that is not running
    stale_save.write_bytes(b"half a file")
    stale_log.write_text("half a log")
    out = run_cli("run", "--arm", "kinematic", "--fast", "--episodes", "1", "--save", str(ckpt), "--log", str(log))
    assert out.returncode == 0, out.stderr
    assert not stale_save.exists() and not stale_log.exists()
    assert ckpt.exists() and '"type":"episode"' in log.read_text()


def test_tick_stats_count_every_tick_and_stay_bounded():
    from gripdrive.control import TickStats

    stats = TickStats(keep=1000)
    for i in range(4700):
        stats.add(0.001 * (i % 7), 0.0005)
    summary = stats.summary()
    assert summary["ticks"] == 4700 and len(stats.lateness) == 1000
    exact = sorted(0.001 * (i % 7) for i in range(4700))
    for q, key in ((0.5, "p50"), (0.99, "p99")):  # the histogram's percentiles are within one bin (2.3 %)
        true = exact[round(q * 4699)] * 1e3
        assert true <= summary["lateness_ms"][key] <= true * 1.024 + 1e-9
    assert summary["lateness_ms"]["max"] == 6.0 and TickStats().summary()["lateness_ms"]["p99"] == 0.0
