"""The DBC file of the protocol, generated from the same table as the codec.

``python -m gripdrive.protocol.dbc [--node N] [-o FILE]`` writes it; the shipped ``gripdrive.dbc`` is node 1
and a test checks it equals this output and that cantools decodes every codec frame to the same values.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .schema import (
    COUNTER_BITS,
    CRC_BYTE,
    DLC,
    FROM_HOST,
    GRIP_NONE,
    HEARTBEAT_PERIOD_S,
    LAYOUT,
    PROTOCOL_VERSION,
    STATUS_PERIOD_S,
    Kind,
    frame_id,
)

SHIPPED = Path(__file__).with_name("gripdrive.dbc")
# Frames sent on a fixed period (firmware_protocol.md §3), as DBC tools expect them: GenMsgCycleTime in ms.
CYCLE_MS: dict[Kind, int] = {Kind.HEARTBEAT: round(HEARTBEAT_PERIOD_S * 1000),
                             Kind.HOST_HEARTBEAT: round(HEARTBEAT_PERIOD_S * 1000),
                             Kind.STATUS: round(STATUS_PERIOD_S * 1000)}


def _signal(name: str, start: int, length: int, signed: bool, lo: int, hi: int, unit: str, rx: str) -> str:
    return f' SG_ {name} : {start}|{length}@1{"-" if signed else "+"} (1,0) [{lo}|{hi}] "{unit}" {rx}'


def dbc_text(node: int = 1) -> str:
    version = f"{PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]}"
    lines = [f'VERSION "gripdrive protocol {version}"', "", "NS_ :", "", "BS_:", "", "BU_: HOST HAND", ""]
    values: list[str] = []
    comments: list[str] = []
    cycles: list[str] = []
    for kind in Kind:
        can_id = frame_id(kind, node)
        tx, rx = ("HOST", "HAND") if kind in FROM_HOST else ("HAND", "HOST")
        lines.append(f"BO_ {can_id} GD_{kind.name}: {DLC} {tx}")  # prefixed: VERSION is a DBC keyword
        lines.append(_signal("counter", COUNTER_BITS[0], COUNTER_BITS[1], False, 0, 15, "", rx))
        for f in LAYOUT[kind]:
            hi = 255 if f.limit == "grip" else f.max_value
            lines.append(_signal(f.name, f.start_bit, f.length, f.signed, f.minimum, hi, f.unit, rx))
            if f.choices is not None:
                pairs = " ".join(f'{int(c)} "{c.name}"' for c in f.choices)
                values.append(f"VAL_ {can_id} {f.name} {pairs} ;")
            elif f.limit == "grip":  # 0..n-1 are grip indices, shown as numbers; one value has a name
                values.append(f'VAL_ {can_id} {f.name} {GRIP_NONE} "NO_GRIP" ;')
        lines.append(_signal("crc", CRC_BYTE * 8, 8, False, 0, 255, "", rx))
        lines.append("")
        comments.append(f'CM_ BO_ {can_id} "{kind.value} frame, node {node}; CRC-8/SAE-J1850 over id + bytes 0-6";')
        if kind in CYCLE_MS:
            cycles.append(f'BA_ "GenMsgCycleTime" BO_ {can_id} {CYCLE_MS[kind]};')
    attributes = ['BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;', 'BA_DEF_DEF_ "GenMsgCycleTime" 0;', *cycles]
    return "\n".join(lines + comments + [""] + attributes + [""] + values) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gripdrive.protocol.dbc")
    ap.add_argument("--node", type=int, default=1)
    ap.add_argument("-o", "--output", type=Path)
    args = ap.parse_args(argv)
    text = dbc_text(args.node)
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
