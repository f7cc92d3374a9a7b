"""CRC-8/SAE-J1850: polynomial 0x1D, init 0xFF, no reflection, xor-out 0xFF; check("123456789") = 0x4B."""

from __future__ import annotations


def _table() -> tuple[int, ...]:
    out = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        out.append(crc)
    return tuple(out)


_TABLE = _table()
CHECK_VALUE = 0x4B


def crc8_j1850(data: bytes) -> int:
    crc = 0xFF
    for b in data:
        crc = _TABLE[crc ^ b]
    return crc ^ 0xFF
