"""The real WebSocket client against the v6 emulator over loopback."""

import asyncio
import json

import pytest

from gripdrive.sensing import Gesture, RollClassifier
from gripdrive.sensing.leap import LeapWebSocketSensor, parse_frame
from sim_devices.leap_server import LeapEmulator, hand_json


async def until(pred, timeout=3.0):
    end = asyncio.get_running_loop().time() + timeout
    while not pred():
        assert asyncio.get_running_loop().time() < end, "condition not reached"
        await asyncio.sleep(0.005)


@pytest.fixture
async def leap():
    state = {"roll": -90.0, "hand": "right", "visible": True}
    emu = LeapEmulator(lambda: (state["roll"], state["hand"], 0.9) if state["visible"] else None)
    await emu.start()
    sensor = LeapWebSocketSensor(emu.url, backoff_s=(0.02, 0.1))
    await sensor.start()
    await sensor.wait_connected()
    yield emu, sensor, state
    await sensor.close()
    await emu.close()


@pytest.mark.parametrize("roll,expected", [(-90, Gesture.UP), (90, Gesture.DOWN), (0, Gesture.UNKNOWN),
                                           (-60, Gesture.UP), (179, Gesture.UNKNOWN)])
async def test_handshake_and_rolls_through_the_classifier(leap, roll, expected):
    emu, sensor, state = leap
    state["roll"] = roll
    await until(lambda: sensor.latest() is not None and abs(sensor.latest().roll_deg - roll) < 1e-6)
    assert RollClassifier().classify(sensor.latest(), sensor.clock()) is expected
    assert {"background": True} in emu.received and {"focused": True} in emu.received


def test_parse_picks_the_configured_hand_and_computes_roll():
    frame = json.dumps({"hands": [hand_json(30.0, "left", 0.5), hand_json(-90.0, "right", 0.8)]})
    assert parse_frame(frame, "right", 1.0).roll_deg == pytest.approx(-90.0)
    left = parse_frame(frame, "left", 1.0)
    assert left.roll_deg == pytest.approx(30.0) and left.confidence == 0.5
    assert parse_frame(json.dumps({"hands": []}), "right", 1.0) is None


async def test_hand_out_of_view_is_unknown_at_once(leap):
    emu, sensor, state = leap
    state["visible"] = False
    await until(lambda: sensor.latest() is None)
    assert sensor.stats["no_hand"] > 0


async def test_disconnect_is_unknown_within_two_ticks_then_reconnects(leap):
    emu, sensor, state = leap
    clf = RollClassifier()
    await until(lambda: sensor.latest() is not None)
    await emu.drop_clients()
    t0 = asyncio.get_running_loop().time()
    await until(lambda: clf.classify(sensor.latest(), sensor.clock()) is Gesture.UNKNOWN, 0.2)
    assert asyncio.get_running_loop().time() - t0 <= 0.2, "UNKNOWN within 2 ticks of 100 ms"
    await until(lambda: sensor.stats["connects"] >= 2)
    await until(lambda: sensor.latest() is not None)


async def test_malformed_json_is_counted_and_the_connection_kept(leap):
    emu, sensor, state = leap
    connects = sensor.stats["connects"]
    for junk in ["{not json", json.dumps({"hands": "nope"}), json.dumps({"hands": [{"type": "right"}]}), "[]"]:
        await emu.send_raw(junk)
    await until(lambda: sensor.stats["malformed"] >= 4)
    await asyncio.sleep(0.05)
    assert sensor.stats["connects"] == connects and sensor.latest() is not None


async def test_oversized_frame_is_counted_and_the_connection_made_again(leap):
    emu, sensor, state = leap
    sensor.max_frame_bytes = 1024  # takes effect on the next connection; force one
    await emu.drop_clients()
    await until(lambda: sensor.stats["connects"] >= 2)
    await emu.send_raw(json.dumps({"hands": [], "pad": "x" * 4096}))
    await until(lambda: sensor.stats["oversized"] >= 1)
    await until(lambda: sensor.stats["connects"] >= 3)


async def test_wrong_version_is_refused_and_counted():
    emu = LeapEmulator(lambda: (-90.0, "right", 0.9), version=7)
    await emu.start()
    sensor = LeapWebSocketSensor(emu.url, backoff_s=(0.02, 0.05))
    await sensor.start()
    await until(lambda: sensor.stats["bad_version"] >= 2)
    assert sensor.latest() is None and not sensor.connected
    await sensor.close()
    await emu.close()


async def test_replay_of_a_recorded_file(tmp_path):
    path = tmp_path / "rec.jsonl"
    frames = [{"id": i, "timestamp": i * 9000, "hands": [hand_json(-90.0 + i, "right", 0.9)]} for i in range(20)]
    path.write_text("\n".join(json.dumps(f) for f in frames))
    emu = LeapEmulator.from_recording(path)
    await emu.start()
    sensor = LeapWebSocketSensor(emu.url, backoff_s=(1.0, 1.0))
    await sensor.start()
    await until(lambda: sensor.stats["frames"] >= 20)
    await sensor.close()
    await emu.close()


async def test_the_control_loop_learns_through_the_websocket(tmp_path):
    """The SIV learner, the simulated user's hand served over a real WebSocket, read by the real client."""
    from gripdrive.clock import RealClock
    from gripdrive.control import ControlLoop
    from gripdrive.learner import AgentConfig, SarsaAgent
    from gripdrive.task import Task, TaskSpec
    from sim_devices.device import SimArmDevice
    from sim_devices.user import SimulatedUser, UserProfile
    from sim_devices.world import SimEpisodes, UserWatches, user_feed

    spec = TaskSpec(max_steps=60)
    clock = RealClock()
    user = SimulatedUser(spec, UserProfile(dropout_rate=0.0), preference=(1, 3), seed=4, clock=clock.now)
    feed = user_feed(user)
    emu = LeapEmulator(lambda: None if (v := feed()) is None else (v[0], "right", v[1]))
    await emu.start()
    sensor = LeapWebSocketSensor(emu.url)
    await sensor.start()
    await sensor.wait_connected()
    device = SimArmDevice(spec, backend="kinematic")
    agent = SarsaAgent(AgentConfig(n_actions=spec.n_actions, features="siv", seed=5))
    seen = []
    loop = ControlLoop(device, agent, Task(spec), sensor, user, RollClassifier(), clock,
                       SimEpisodes(device.place_object, user, spec.n_objects, seed=6), rate_hz=100.0,
                       observers=[UserWatches(user)], on_tick=lambda rec: seen.append(rec["gesture"]))
    try:
        records = await asyncio.wait_for(loop.run(4), 30)
    finally:
        await device.close()
        await sensor.close()
        await emu.close()
    assert len(records) == 4
    assert {-1, 1} <= set(seen), "thumbs up and down reached the learner over the WebSocket"
    assert agent.steps > 0 and sensor.stats["malformed"] == 0


@pytest.mark.parametrize("frame", [
    "[" * 100_000 + "]" * 100_000,  # nested deeper than the parser goes
    '{"hands": [{"type": "right", "palmNormal": [' + "9" * 400 + ', 0, 0]}]}',  # a 400-digit number
    '{"hands": [{"type": "right", "palmNormal": [true, false, true]}]}',  # booleans are not numbers
    '{"hands": [{"type": "right", "palmNormal": [NaN, 0, 0]}]}',
])
def test_hostile_frames_are_refused_as_malformed_and_the_reader_goes_on(frame):
    from gripdrive.sensing.leap import LeapWebSocketSensor

    sensor = LeapWebSocketSensor(side="right")
    sensor._on_message(frame)
    assert sensor.stats["malformed"] == 1 and sensor._sample is None
    sensor._on_message('{"hands": [{"type": "right", "palmNormal": [0.0, -1.0, 0.0], "confidence": 1.0}]}')
    assert sensor._sample is not None and sensor.stats["frames"] == 1


async def test_a_sensor_lost_mid_run_is_reported_and_its_outage_measured(leap, caplog):
    emu, sensor, state = leap
    port = emu.port
    await until(lambda: sensor.latest() is not None)
    await emu.close()  # the service goes away for a while
    await until(lambda: not sensor.connected)
    await asyncio.sleep(0.3)
    back = LeapEmulator(lambda: (-90.0, "right", 0.9), port=port)
    await back.start()
    try:
        await until(lambda: sensor.connected and sensor.latest() is not None, 3.0)
        health = sensor.health()
        assert health["outage_s"] >= 0.3 and health["disconnects"] >= 1
        assert "lost" in caplog.text and "back after" in caplog.text
    finally:
        await back.close()
