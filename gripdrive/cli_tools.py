"""Sub-commands beyond ``run``; each adds its parser here and imports its code only when it runs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

PARSERS: list[Callable[[Any], None]] = []
