import argparse
import asyncio
import json
import subprocess
import sys
import threading
from pathlib import Path

import can
import pytest

from gripdrive.app.monitor import TrafficDecoder, cmd_monitor
from gripdrive.devices.canbus import open_bus
from gripdrive.protocol import Encoder, Kind
from sim_devices.can_hand import FirmwareEmulator


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
async def test_monitor_decodes_live_traffic_and_records_it(tmp_path, suffix, capsys):
    channel = f"mon{suffix[1:]}"
    bus = open_bus("virtual", channel, node=1)
    emu = FirmwareEmulator(bus, 1)
    await emu.start()
    record = tmp_path / f"traffic{suffix}"
    args = argparse.Namespace(interface="virtual", channel=channel, bitrate=None, record=str(record),
                              duration=0.6, count=None, quiet=False, node=None)
    t = threading.Thread(target=cmd_monitor, args=(args,))
    t.start()
    while t.is_alive():
        await asyncio.sleep(0.02)
    await emu.stop()
    bus.shutdown()
    out = capsys.readouterr().out
    assert "heartbeat" in out and "status" in out
    assert "state=PRE_OPERATIONAL" in out or "state=OPERATIONAL" in out, "enumerations by name, as cantools shows"
    frames = list(can.LogReader(str(record)))
    assert len(frames) >= 5 and {f.arbitration_id for f in frames} >= {0x701, 0x201}


def test_a_rejected_frame_is_shown_with_its_reason():
    dec = TrafficDecoder()
    can_id, data = Encoder(1).encode(Kind.STATUS, position=1)
    bad = bytes(data[:7]) + bytes([data[7] ^ 0xFF])
    line = dec.describe(can.Message(arbitration_id=can_id, data=bad, is_extended_id=False))
    assert "REJECTED (crc)" in line and dec.rejects["crc"] == 1


def test_run_over_the_can_path_with_the_emulated_hand_from_the_cli(tmp_path):
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "--interface", "virtual",
                          "--channel", "clitest", "--emulate", "--arm", "kinematic", "--fast", "--episodes", "2",
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["episodes"] == 2 and summary["device"] == "can" and summary["aborted"] == 0


@pytest.mark.parametrize("args,code,needle", [
    (["sim-hand", "--interface", "nosuch", "--channel", "x"], 2, "--interface nosuch"),
    (["monitor", "--interface", "nosuch", "--channel", "x"], 2, "--interface nosuch"),
    (["monitor", "--interface", "virtual", "--channel", "x", "--record", "traffic.xyz"], 2, "--record"),
])
def test_bad_bus_arguments_give_one_line_not_a_traceback(args, code, needle, tmp_path):
    out = subprocess.run([sys.executable, "-m", "gripdrive", *args], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    assert out.returncode == code and needle in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


@pytest.mark.skipif(Path("/sys/class/net/vcan0").exists(), reason="this kernel has a vcan0")
def test_no_socketcan_is_one_line_and_exit_1():
    for cmd in ("sim-hand", "monitor"):
        out = subprocess.run([sys.executable, "-m", "gripdrive", cmd, "--interface", "socketcan", "--channel",
                              "vcan0"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 1 and "cannot open socketcan:vcan0" in out.stderr, out.stderr
        assert "Traceback" not in out.stderr


def test_python_can_short_flags_on_run(tmp_path):
    log = tmp_path / "run.jsonl"
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "-i", "virtual", "-c",
                          "shortflags", "-b", "500000", "--emulate", "--arm", "kinematic", "--fast", "--episodes", "1",
                          "--log", str(log)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    settings = json.loads(log.read_text().splitlines()[0])["settings"]["can"]
    assert (settings["interface"], settings["channel"], settings["bitrate"]) == ("virtual", "shortflags", 500_000)


def test_values_are_named_as_cantools_names_them_with_the_shipped_dbc():
    cantools = pytest.importorskip("cantools")
    from gripdrive.app.monitor import value_name
    from gripdrive.protocol import GRIP_NONE
    from gripdrive.protocol.dbc import SHIPPED
    db = cantools.database.load_file(str(SHIPPED))
    can_id, data = Encoder(1).encode(Kind.STATUS, position=2, grip=GRIP_NONE, state=2, motion=1)
    ours = TrafficDecoder().describe(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    theirs = db.decode_message(can_id, data)
    for field in ("grip", "state", "motion"):
        assert f"{field}={theirs[field]}" in ours, (field, ours)
    assert value_name(Kind.STATUS, "grip", 3) == 3 and db.get_message_by_frame_id(can_id).cycle_time == 50


async def test_monitor_node_filter_shows_one_node_only(capsys):
    bus = open_bus("virtual", "nodefilter")
    emus = [FirmwareEmulator(open_bus("virtual", "nodefilter", node=n), n) for n in (1, 2)]
    for e in emus:
        await e.start()
    args = argparse.Namespace(interface="virtual", channel="nodefilter", bitrate=None, record=None,
                              duration=0.5, count=None, quiet=False, node=2)
    t = threading.Thread(target=cmd_monitor, args=(args,))
    t.start()
    while t.is_alive():
        await asyncio.sleep(0.02)
    for e in emus:
        await e.stop()
        e.bus.shutdown()
    bus.shutdown()
    lines = [ln for ln in capsys.readouterr().out.splitlines() if " node " in ln]
    assert lines and all(" node 2 " in ln for ln in lines)


def test_python_can_configuration_is_used_when_no_flag_names_the_bus(tmp_path):
    """No -i/-c: python-can's own configuration (here ~/.canrc, as its tools read it) picks the bus."""
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = fromcanrc\n")
    env = {**__import__("os").environ, "HOME": str(tmp_path)}
    for k in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        env.pop(k, None)
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "--emulate", "--arm",
                          "kinematic", "--fast", "--episodes", "1", "--json"], capture_output=True, text=True,
                         timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    bad = subprocess.run([sys.executable, "-m", "gripdrive", "monitor", "--duration", "0.1"], capture_output=True,
                         text=True, timeout=60, env={**env, "CAN_INTERFACE": "nosuchbus"})
    assert bad.returncode == 2 and "nosuchbus" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


@pytest.mark.parametrize("suffix", [".blf", ".log"])
def test_run_records_its_can_traffic_both_ways_for_python_can_and_cantools(tmp_path, suffix):
    cantools = pytest.importorskip("cantools")
    from gripdrive.protocol.dbc import SHIPPED
    record = tmp_path / f"run{suffix}"
    record.write_bytes(b"an older recording")
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "-i", "virtual", "-c",
                          f"record{suffix[1:]}", "--emulate", "--arm", "kinematic", "--fast", "--episodes", "2",
                          "--record", str(record), "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    db = cantools.database.load_file(str(SHIPPED))
    names = [db.get_message_by_frame_id(m.arbitration_id).name for m in can.LogReader(str(record))]
    for m in can.LogReader(str(record)):
        db.decode_message(m.arbitration_id, m.data)  # every recorded frame decodes
    assert names.count("GD_COMMAND") == names.count("GD_ACK") > 0, "the host's commands and the hand's ACKs"
    assert "GD_HOST_HEARTBEAT" in names and "GD_HEARTBEAT" in names
    assert not list(tmp_path.glob(".*partial*"))


def test_a_run_that_never_reached_the_bus_leaves_an_old_recording_alone(tmp_path):
    record = tmp_path / "old.asc"
    record.write_text("kept")
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--device", "can", "-i", "virtual", "-c",
                          "nobodyhome", "--test-port", "--fast", "--record", str(record)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr  # no hand answers on that bus
    assert record.read_text() == "kept"
    assert not list(tmp_path.glob(".*partial*"))
