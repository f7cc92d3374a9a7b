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
