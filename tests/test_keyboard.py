import asyncio
import os
import pty
import termios

import pytest

from gripdrive.sensing.keyboard import SpaceBar


async def test_space_presses_and_the_terminal_is_restored_after_an_exception():
    master, slave = pty.openpty()
    try:
        before = termios.tcgetattr(slave)
        bar = SpaceBar(fd=slave)
        with pytest.raises(RuntimeError):
            try:
                await bar.start()
                assert termios.tcgetattr(slave)[3] & termios.ICANON == 0, "cbreak while running"
                os.write(master, b"  x ")
                for _ in range(100):
                    if len(bar._pending) >= 3:
                        break
                    await asyncio.sleep(0.01)
                assert [p.source for p in bar.drain()] == ["keyboard"] * 3
                raise RuntimeError("a crash inside the run")
            finally:
                await bar.close()
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


LEAP_SERVICE = """
import asyncio
from sim_devices.leap_server import LeapEmulator
async def main():
    emulator = LeapEmulator(lambda: None)
    await emulator.start()
    print(emulator.url, flush=True)
    await asyncio.Event().wait()
asyncio.run(main())
"""


def test_a_person_at_the_terminal_presses_the_space_bar_during_gripdrive_run(tmp_path):
    """--user real: the space bar in the run's terminal reaches the learner as presses; the terminal is put
    back when the run stops."""
    import json
    import signal
    import subprocess
    import sys
    import time

    # A Leap service with no hand in view: the sensor must be reachable at start-up, the gesture UNKNOWN.
    service = subprocess.Popen([sys.executable, "-c", LEAP_SERVICE], stdout=subprocess.PIPE, text=True)
    url = service.stdout.readline().strip()
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    log = tmp_path / "run.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "run", "--user", "real", "--sensor", "leap",
                             "--leap-url", url, "--arm", "kinematic", "--episodes", "5",
                             "--log", str(log), "--log-ticks"], stdin=slave, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(50):
            if "Ctrl-C stops" in proc.stderr.readline():
                break
        time.sleep(0.5)
        os.write(master, b"   ")
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
        assert proc.returncode == 130
        assert termios.tcgetattr(slave) == before, "the terminal is restored"
    finally:
        os.close(master)
        os.close(slave)
        service.kill()
        service.wait()
    ticks = [json.loads(line) for line in log.read_text().splitlines() if '"tick"' in line]
    assert sum(t["presses"] for t in ticks) == 3
