"""Sub-commands beyond ``run``: each adds its parser (importing its module when the parser is built)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def _sim_hand(sub: Any) -> None:
    from .sim_hand import add_parser

    add_parser(sub)


def _monitor(sub: Any) -> None:
    from .monitor import add_parser

    add_parser(sub)


def _sensor_check(sub: Any) -> None:
    from .sensor_check import add_parser

    add_parser(sub)


def _experiment(sub: Any) -> None:
    from .experiments.cli import add_parser

    add_parser(sub)


def _view(sub: Any) -> None:
    from .view.cli import add_parser

    add_parser(sub)


PARSERS: list[Callable[[Any], None]] = [_sim_hand, _monitor, _sensor_check, _experiment, _view]
