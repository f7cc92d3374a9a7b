import asyncio
from collections import Counter

import pytest

from gripdrive.sensing import Gesture, RollClassifier
from gripdrive.sensing.serial_imu import LineError, LineReader, SerialRollSensor, format_line, parse_line
from sim_devices.serial_imu import SerialImuEmulator


async def until(pred, timeout=3.0):
    end = asyncio.get_running_loop().time() + timeout
    while not pred():
        assert asyncio.get_running_loop().time() < end, "condition not reached"
        await asyncio.sleep(0.005)


def test_line_round_trip_and_checksum():
    line = format_line(1742, -88.25, 0.97)
    assert line.startswith(b"$GDR,1742,-88.25,0.97*") and line.endswith(b"\r\n")
    assert parse_line(line.rstrip(b"\r\n")) == (1742, -88.25, 0.97)
    assert parse_line(format_line(3, None, None).rstrip(b"\r\n")) == (3, None, None)
    with pytest.raises(LineError):
        parse_line(line.rstrip(b"\r\n").replace(b"88", b"89"))


def test_reader_resynchronises_after_garbage_and_partial_lines():
    stats = Counter()
    r = LineReader(stats)
    good = format_line(1, -90.0, 0.9)
    stream = b"\x00\xffnoise" + b"$GDR,12,-4" + good + b"x" * 100 + good[:10] + good[10:] + b"$" + b"A" * 200
    lines = []
    for i in range(0, len(stream), 7):  # arrives in pieces
        lines += r.feed(stream[i:i + 7])
    assert [parse_line(x) for x in lines] == [(1, -90.0, 0.9), (1, -90.0, 0.9)]
    assert stats["garbage_bytes"] > 0 and stats["partial_lines"] >= 1 and stats["long_lines"] >= 1


async def test_sensor_against_the_emulator_with_garbage_on_the_line():
    state = {"roll": -90.0}
    emu = SerialImuEmulator(lambda: (state["roll"], 0.9), garbage_rate=0.3, seed=1)
    await emu.start()
    sensor = SerialRollSensor(emu.url, reconnect_s=0.05)
    await sensor.start()
    try:
        await until(lambda: sensor.stats["samples"] > 20)
        assert RollClassifier().classify(sensor.latest(), sensor.clock()) is Gesture.UP
        state["roll"] = 90.0
        await until(lambda: sensor.latest() is not None and sensor.latest().roll_deg == 90.0)
        bad = sum(v for k, v in sensor.stats.items() if k.startswith("bad_") or k in ("partial_lines",
                                                                                      "garbage_bytes"))
        assert bad > 0, "garbage was seen and counted"
    finally:
        await sensor.close()
        await emu.close()


async def test_lost_link_reads_unknown_and_reconnects():
    emu = SerialImuEmulator(lambda: (-90.0, 0.9))
    await emu.start()
    sensor = SerialRollSensor(emu.url, reconnect_s=0.05)
    await sensor.start()
    try:
        await until(lambda: sensor.latest() is not None)
        for w in list(emu._writers):
            w.close()
        await until(lambda: sensor.stats["opens"] >= 2, 5.0)
        await until(lambda: sensor.latest() is not None)
    finally:
        await sensor.close()
        await emu.close()


async def test_a_silent_port_is_found_at_start_up():
    """A port that opens but never sends a valid line (a dead IMU, the wrong baud rate): one clear error."""
    from gripdrive.sensing import SensorError

    async def mute(reader, writer):
        await reader.read()  # accept and say nothing

    server = await asyncio.start_server(mute, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    sensor = SerialRollSensor(f"socket://127.0.0.1:{port}", reconnect_s=0.05)
    await sensor.start()
    try:
        with pytest.raises(SensorError, match="no roll samples"):
            await sensor.wait_connected(0.5)
    finally:
        await sensor.close()
        server.close()


async def test_an_imu_lost_mid_run_is_reported_reads_unknown_and_its_outage_is_counted(caplog):
    emu = SerialImuEmulator(lambda: (-90.0, 0.9))
    await emu.start()
    port = int(emu.url.rsplit(":", 1)[1])
    sensor = SerialRollSensor(emu.url, reconnect_s=0.05, silence_s=0.3)
    await sensor.start()
    try:
        await sensor.wait_connected(3.0)
        await emu.close()  # the IMU is unplugged
        await until(lambda: sensor.health()["disconnects"] == 1, 5.0)
        assert sensor.latest() is None and not sensor.connected
        await asyncio.sleep(0.3)
        emu = SerialImuEmulator(lambda: (-90.0, 0.9), port=port)  # plugged back in
        await emu.start()
        await until(lambda: sensor.connected, 5.0)
        health = sensor.health()
        assert health["disconnects"] == 1 and health["outage_s"] >= 0.3
        messages = [r.getMessage() for r in caplog.records]
        assert any("lost" in m for m in messages) and any("back after" in m for m in messages)
    finally:
        await sensor.close()
        await emu.close()
