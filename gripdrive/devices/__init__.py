"""Device interface and drivers. Import a driver from its module (``gripdrive.devices.can``, ``.sim``)."""

from .base import (
    Capabilities,
    Command,
    CommandKind,
    CommandRejected,
    CommandTimeout,
    Device,
    DeviceError,
    DeviceFault,
    DeviceLost,
    DeviceState,
    Direction,
    Fault,
    GraspState,
    Lifecycle,
    NotActiveError,
)

__all__ = [
    "Capabilities", "Command", "CommandKind", "CommandRejected", "CommandTimeout", "Device", "DeviceError",
    "DeviceFault", "DeviceLost", "DeviceState", "Direction", "Fault", "GraspState", "Lifecycle",
    "NotActiveError",
]
