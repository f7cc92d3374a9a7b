"""SerialRollSensor: a wrist IMU streaming its roll over a serial port (pyserial; any URL it opens:
``/dev/ttyACM0``, ``socket://host:port``, ``loop://``).

Line protocol (ASCII, one sample per line, NMEA-style)::

    $GDR,<seq>,<roll_deg>,<confidence>*<CS>\r\n
    $GDR,1742,-88.25,0.97*5B

* ``seq``: 0-65535, +1 per sample (wraps): gaps are counted as lost samples;
* ``roll_deg``: -180.00..180.00, the Leap convention (right thumbs up -90);
* ``confidence``: 0.00..1.00;
* ``CS``: two hex digits, XOR of every byte between ``$`` and ``*``.
A line longer than 80 bytes, without ``$``, with a bad checksum or bad fields is discarded and counted; the
reader resynchronises on the next ``$``. A line with no hand in view is ``$GDR,<seq>,,*CS`` (empty fields).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable

from .base import GestureSample, GestureSensor, SensorError, Side

log = logging.getLogger(__name__)

MAX_LINE = 80
SILENCE_S = 1.0  # no valid line for this long (at 50-100 Hz): the IMU is gone even if the port is open


def checksum(body: bytes) -> int:
    cs = 0
    for b in body:
        cs ^= b
    return cs


def format_line(seq: int, roll_deg: float | None, confidence: float | None) -> bytes:
    fields = f"GDR,{seq & 0xFFFF}," + ("," if roll_deg is None else f"{roll_deg:.2f},{confidence:.2f}")
    body = fields.encode()
    return b"$" + body + f"*{checksum(body):02X}\r\n".encode()


class LineError(ValueError):
    """A line that breaks the protocol; ``args[0]`` is the counter key (framing, checksum, fields, range)."""


def parse_line(line: bytes) -> tuple[int, float | None, float | None]:
    """(seq, roll, confidence) from one line without its line end; raises LineError."""
    if not line.startswith(b"$") or b"*" not in line:
        raise LineError("framing")
    body, _, cs = line[1:].rpartition(b"*")
    try:
        if int(cs, 16) != checksum(body) or len(cs) != 2:
            raise LineError("checksum")
    except ValueError:
        raise LineError("checksum") from None
    parts = body.split(b",")
    if len(parts) != 4 or parts[0] != b"GDR":
        raise LineError("fields")
    try:
        seq = int(parts[1])
        if not 0 <= seq <= 0xFFFF:
            raise LineError("fields")
        if parts[2] == b"" and parts[3] == b"":
            return seq, None, None
        roll, conf = float(parts[2]), float(parts[3])
    except ValueError:
        raise LineError("fields") from None
    if not (-180.0 <= roll <= 180.0 and 0.0 <= conf <= 1.0):
        raise LineError("range")
    return seq, roll, conf


class LineReader:
    """Bytes in, complete lines out; garbage and over-long lines are dropped up to the next ``$``."""

    def __init__(self, stats: Counter[str]) -> None:
        self.buf = bytearray()
        self.stats = stats

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        lines: list[bytes] = []
        while True:
            start = self.buf.find(b"$")
            if start < 0:
                if self.buf:
                    self.stats["garbage_bytes"] += len(self.buf)
                self.buf.clear()
                return lines
            if start:
                self.stats["garbage_bytes"] += start
                del self.buf[:start]
            end = self.buf.find(b"\n")
            nxt = self.buf.find(b"$", 1)
            if 0 <= nxt < (end if end >= 0 else len(self.buf)):  # a new line began: the partial one is lost
                self.stats["partial_lines"] += 1
                del self.buf[:nxt]
                continue
            if end < 0:
                if len(self.buf) > MAX_LINE:
                    self.stats["long_lines"] += 1
                    self.buf.clear()
                return lines
            line = bytes(self.buf[:end]).rstrip(b"\r")
            del self.buf[: end + 1]
            if len(line) > MAX_LINE:
                self.stats["long_lines"] += 1
                continue
            lines.append(line)


class SerialRollSensor(GestureSensor):
    """Reads in a thread (pyserial is blocking); the newest sample is handed over by assignment."""

    def __init__(self, port: str, baudrate: int = 115200, side: Side = "right",
                 clock: Callable[[], float] = time.monotonic, reconnect_s: float = 0.5,
                 silence_s: float = SILENCE_S) -> None:
        self.port, self.baudrate, self.side, self.clock = port, baudrate, side, clock
        self.reconnect_s, self.silence_s = reconnect_s, silence_s
        self.stats: Counter[str] = Counter()
        self._sample: GestureSample | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_seq: int | None = None
        self._heard_at: float | None = None  # monotonic time of the last valid line
        self._lost_at: float | None = None  # when the sensor went quiet or its port failed, after it had spoken
        self._outage_s = 0.0

    def latest(self) -> GestureSample | None:
        return self._sample

    @property
    def connected(self) -> bool:
        """The port is open and a valid line came within ``silence_s``."""
        return self._heard_at is not None and self._lost_at is None

    def health(self) -> dict[str, float]:
        ongoing = time.monotonic() - self._lost_at if self._lost_at is not None else 0.0
        return {"outage_s": round(self._outage_s + ongoing, 3), "disconnects": self.stats["disconnects"]}

    async def wait_connected(self, timeout_s: float = 5.0) -> None:
        """Until the first valid line; SensorError when none came within ``timeout_s`` (a wrong port, a dead
        IMU, the wrong baud rate)."""
        end = time.monotonic() + timeout_s
        while self._heard_at is None:
            if time.monotonic() > end:
                raise SensorError(f"no roll samples on {self.port} at {self.baudrate} baud")
            await asyncio.sleep(0.01)

    def _went_quiet(self, why: str) -> None:
        self._sample = None  # UNKNOWN until it is back
        if self._heard_at is not None and self._lost_at is None:
            self._lost_at = time.monotonic()
            self.stats["disconnects"] += 1
            log.warning("serial IMU on %s lost (%s): gestures UNKNOWN until it is back", self.port, why)

    async def start(self) -> None:
        import serial  # noqa: F401  (fail here, clearly, if pyserial is missing)

        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name=f"serial-roll {self.port}", daemon=True)
            self._thread.start()

    async def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _run(self) -> None:
        import serial

        while not self._stop.is_set():
            try:
                port = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0.05)
            except (serial.SerialException, OSError, ValueError):
                self.stats["open_failures"] += 1
                self._went_quiet("cannot open the port")
                self._stop.wait(self.reconnect_s)
                continue
            self.stats["opens"] += 1
            reader = LineReader(self.stats)
            try:
                while not self._stop.is_set():
                    data = port.read(256)
                    for line in reader.feed(data):
                        self._on_line(line)
                    if self._heard_at is not None and time.monotonic() - self._heard_at > self.silence_s:
                        self._went_quiet(f"no valid line for {self.silence_s:g} s")
            except (serial.SerialException, OSError):
                self.stats["link_errors"] += 1
            finally:
                with contextlib.suppress(Exception):
                    port.close()
            self._went_quiet("the port failed")
            self._stop.wait(self.reconnect_s)

    def _on_line(self, line: bytes) -> None:
        try:
            seq, roll, conf = parse_line(line)
        except LineError as e:
            self.stats[f"bad_{e.args[0]}"] += 1
            return
        self.stats["samples"] += 1
        self._heard_at = time.monotonic()
        if self._lost_at is not None:
            out = self._heard_at - self._lost_at
            self._outage_s += out
            self._lost_at = None
            log.warning("serial IMU on %s back after %.1f s", self.port, out)
        if self._last_seq is not None:
            gap = (seq - self._last_seq - 1) & 0xFFFF
            if gap and gap < 0x8000:
                self.stats["lost_samples"] += gap
        self._last_seq = seq
        self._sample = None if roll is None else GestureSample(roll, self.side, float(conf or 0.0), self.clock())

