"""The emulator's test port (firmware_protocol.md §9): SIM frames a test or a simulated run sends, over the
host's own bus, to an *emulated* hand — placing objects, pressing its button, injecting faults, reboots,
silence. A real hand ignores them, so only runs told that the hand is emulated use this (``--emulate``,
``--test-port``); the product's CanHand knows nothing of it."""

from __future__ import annotations

import weakref

import can

from gripdrive.devices.can import CanHand
from gripdrive.protocol import Encoder, Kind, SimOp

_PORTS: weakref.WeakKeyDictionary[CanHand, EmulatorPort] = weakref.WeakKeyDictionary()


class EmulatorPort:
    def __init__(self, hand: CanHand) -> None:
        self.hand = hand
        self.encoder = Encoder(hand.node)  # the SIM identifier's own alive counter (§3)
        self.sent = 0

    @classmethod
    def of(cls, hand: CanHand) -> EmulatorPort:
        """The one port of ``hand`` (one counter per identifier and sender: never two ports on one hand)."""
        port = _PORTS.get(hand)
        if port is None:
            port = _PORTS[hand] = cls(hand)
        return port

    def send(self, op: SimOp, arg: int = 0, arg2: int = 0) -> None:
        bus = self.hand.bus
        if bus is None:
            raise RuntimeError("the hand is not connected: connect() first")
        can_id, data = self.encoder.encode(Kind.SIM, op=int(op), arg=arg, arg2=arg2)
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        self.sent += 1

    def place_object(self, object_class: int) -> None:
        self.send(SimOp.PLACE_OBJECT, object_class)

    def press_button(self) -> None:
        self.send(SimOp.PRESS_BUTTON)
