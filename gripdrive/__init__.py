"""gripdrive: a driver layer for prosthetic grip controllers with an online grip-preference learner.

Kept import-light on purpose: ``import gripdrive.learner`` must not pull in devices, asyncio or pydantic.
"""

__version__ = "0.1.0"
