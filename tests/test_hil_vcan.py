"""Hardware-in-loop tests on a real kernel vcan: the host driver in this process, the emulated firmware in
another, can-utils on the same bus. Run by scripts/vcan-tests.sh (natively, or in the QEMU VM).

Timing bounds are the protocol's (250 ms host supervision, 300 ms device watchdog); inside the VM, where
Python runs 12-25x slower under TCG, they get ``VM_SLACK_S`` of slack, and the report says so.
"""

from __future__ import annotations

import asyncio
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gripdrive.clock import VirtualClock
from gripdrive.control import ControlLoop
from gripdrive.devices.can import CanHand
from gripdrive.learner import AgentConfig, SarsaAgent
from gripdrive.protocol import Decoder, Encoder, Kind, SimOp
from gripdrive.sensing import RollClassifier
from gripdrive.task import Task, TaskSpec
from sim_devices.emulator_port import EmulatorPort
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches

pytestmark = pytest.mark.vcan

CHANNEL = os.environ.get("GRIPDRIVE_VCAN", "vcan0")
IN_VM = os.environ.get("GRIPDRIVE_IN_VM") == "1"
VM_SLACK_S = 0.15 if IN_VM else 0.0
ROOT = Path(__file__).resolve().parents[1]


def vcan_up() -> bool:
    return Path(f"/sys/class/net/{CHANNEL}").exists()


@pytest.fixture(scope="module", autouse=True)
def _require_vcan():
    if not vcan_up():
        pytest.fail(f"{CHANNEL} is not up: run these tests through scripts/vcan-tests.sh")


@pytest.fixture
def emulator():
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "sim-hand", "--interface", "socketcan",
                             "--channel", CHANNEL, "--arm", "kinematic"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    assert line.startswith("sim-hand:"), line
    yield proc
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


def hand(**kw) -> CanHand:
    timeouts = {"ack_timeout_s": 0.25, "retries": 3, "command_timeout_s": 3.0} if IN_VM else {}
    return CanHand(TaskSpec(), interface="socketcan", channel=CHANNEL, **{**timeouts, **kw})


async def wait_for(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "condition not reached"
        await asyncio.sleep(0.005)


async def test_an_episode_over_vcan_between_two_processes(emulator):
    spec = TaskSpec()
    clock = VirtualClock()  # ticks back to back; the bus, the emulator and the heartbeats are real time
    user = SimulatedUser(spec, UserProfile(), preference=(1, 3), seed=1, clock=clock.now)
    async with hand() as h:
        loop = ControlLoop(h, SarsaAgent(AgentConfig(n_actions=spec.n_actions, features="baseline", seed=2)),
                           Task(spec), user, h.button, RollClassifier(stale_after_s=10.0), clock,
                           SimEpisodes(EmulatorPort.of(h).place_object, user, spec.n_objects, seed=3),
                           observers=[UserWatches(user)])
        records = await loop.run(2)
    assert len(records) == 2 and all(r.outcome in ("grasped", "truncated") for r in records)
    assert loop.commands_sent >= sum(r.steps for r in records)
    assert h.decoder.rejects.total() == 0


def test_gripdrive_run_over_vcan_from_the_command_line(emulator):
    """The user's command: the learner in one process, the emulated hand in another, over the kernel bus."""
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "--interface", "socketcan",
                          "--channel", CHANNEL, "--test-port", "--fast", "--episodes", "1", "--json"], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    import json

    summary = json.loads(out.stdout)
    assert summary["device"] == "can" and summary["episodes"] == 1 and summary["aborted"] == 0


async def test_heartbeat_loss_and_device_watchdog_over_vcan(emulator):
    async with hand() as h:
        await h.activate()
        await h.select_grip(1)
        EmulatorPort.of(h).send(SimOp.STOP_HEARTBEAT, 0)
        await wait_for(lambda: h.lost_at is not None)
        assert h.lost_at - h.last_heartbeat <= 0.25 + VM_SLACK_S
        EmulatorPort.of(h).send(SimOp.RESUME_HEARTBEAT)
        await wait_for(lambda: not h._lost)
        await h.clear_fault()
        await h.activate()
        # Now the host goes silent: the hand must stop and latch WATCHDOG by itself.
        h._supervisor.cancel()
        quiet_since = time.monotonic()
        dec = Decoder(1, "host")
        fault_at = None
        import can

        with can.Bus(interface="socketcan", channel=CHANNEL) as spy:
            while time.monotonic() - quiet_since < 3.0:
                msg = spy.recv(timeout=0.1)
                if msg is None or msg.arbitration_id != 0x081:
                    continue
                frame = dec.decode(msg.arbitration_id, bytes(msg.data))
                if frame is not None and frame["code"] == 2:
                    fault_at = time.monotonic()
                    break
        assert fault_at is not None, "no WATCHDOG fault frame"
        assert fault_at - quiet_since <= 0.30 + VM_SLACK_S


async def test_device_reboot_mid_episode_over_vcan(emulator):
    async with hand() as h:
        await h.activate()
        await h.select_grip(2)
        EmulatorPort.of(h).send(SimOp.REBOOT)
        await wait_for(lambda: h.stats["reboots"] == 1)
        with pytest.raises(Exception):  # noqa: B017  (COMM_LOST latched: any motion is refused)
            await h.step(1)
        await wait_for(lambda: not h._lost)
        await asyncio.sleep(0.2)
        await h.clear_fault()
        await h.activate()
        state = await h.select_grip(3)
        assert state.grip == 3


@pytest.mark.skipif(shutil.which("candump") is None or shutil.which("cansend") is None,
                    reason="can-utils missing (scripts/vcanvm/setup.sh installs it)")
async def test_can_utils_interop_candump_decodes_and_cansend_presses_the_button(emulator):
    dump = subprocess.Popen(["candump", "-L", CHANNEL], stdout=subprocess.PIPE, text=True)
    try:
        async with hand() as h:
            await h.activate()
            can_id, data = Encoder(1).encode(Kind.SIM, op=int(SimOp.PRESS_BUTTON))
            # Counter 0 on a fresh sender: the emulator resynchronises (first frame from this sender).
            subprocess.run(["cansend", CHANNEL, f"{can_id:03X}#{data.hex().upper()}"], check=True)
            await wait_for(lambda: len(h.button._pending) == 1)
            await asyncio.sleep(0.3)
    finally:
        dump.terminate()
        out, _ = dump.communicate(timeout=10)
    lines = [line.split() for line in out.splitlines() if len(line.split()) == 3]
    dec = Decoder(1, "host")
    kinds = set()
    for _, _, frame in lines:
        ident, _, payload = frame.partition("#")
        try:
            f = dec.decode(int(ident, 16), bytes.fromhex(payload))
        except Exception:  # noqa: BLE001  (repeats across our own test frames are counted, not fatal)
            continue
        if f is not None:
            kinds.add(f.kind)
    assert {Kind.HEARTBEAT, Kind.STATUS, Kind.ACK} <= kinds, kinds
    assert any(frame.startswith(f"{can_id:03X}#") for _, _, frame in lines), "cansend's frame is on the bus"
