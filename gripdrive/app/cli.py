"""The ``gripdrive`` command: run | sim-hand | monitor | sensor-check | experiment.

Bad arguments or settings print one line and exit with code 2; a device that cannot be reached or does not
recover exits 1 with one line; a run stopped by Ctrl-C exits 130 after a clean shutdown.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from ..config import ConfigError, load_settings
from ..sensing.base import SensorError
from .console import add_bus_arguments
from .errors import EXIT_INTERRUPTED, EXIT_RUNTIME, EXIT_USAGE, RuntimeFailure, UsageError
from .view.cli import add_view_arguments, view_address
from .wiring import DEVICES, SENSORS


class OneLineParser(argparse.ArgumentParser):
    """argparse, but an error is one line ("gripdrive run: error: ...") and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


# ----- run ------------------------------------------------------------------------------------------------
def add_run_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("run", help="run the learner live against a device and a user",
                       description="Learn the user's grip preference online: every tick observe the hand, the "
                                   "gesture and the presses, take one learner step, send one command.")
    p.add_argument("--device", choices=list(DEVICES), default="sim",
                   help="sim: the PyBullet arm (or --arm kinematic); can: a CAN hand (see --interface)")
    p.add_argument("--features", choices=["siv", "baseline", "nosiv"], default=None,
                   help="what the learner sees: siv [grip, gesture] (default), baseline [grip, object size], "
                        "nosiv [grip]; each with the product's context")
    p.add_argument("--agent", dest="features", choices=["siv", "baseline", "nosiv"], default=None,
                   help="the old name of --features (deprecated; kept for one version)")
    p.add_argument("--episodes", type=positive_int, default=30, help="episodes to run (default 30)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--realtime", dest="fast", action="store_false", default=False,
                       help="tick at the configured rate on the wall clock (default)")
    speed.add_argument("--fast", dest="fast", action="store_true",
                       help="virtual clock: ticks back to back (simulated user only)")
    p.add_argument("--config", type=Path, help="settings file (TOML); see README for the sections")
    p.add_argument("--load", type=Path, help="start from a saved learner (.npz)")
    p.add_argument("--save", type=Path, help="save the learner here after every episode and at exit")
    p.add_argument("--log", type=Path, help="write the episode log here (JSON Lines)")
    p.add_argument("--log-ticks", action="store_true", help="also log every tick")
    p.add_argument("--record", type=Path, help="with --device can: record the CAN traffic, both directions, in "
                                               "python-can's format for the suffix (.blf, .asc, .log, .csv, .trc)")
    p.add_argument("--seed", type=int, default=0, help="seed for every random source (default 0)")
    p.add_argument("--json", action="store_true", help="print only a machine-readable summary")
    p.add_argument("--arm", choices=["pybullet", "kinematic"], default="pybullet",
                   help="simulated arm: physics (default) or the light kinematic model")
    p.add_argument("--sensor", choices=["sim", *SENSORS], default="sim",
                   help="gesture source: the simulated user (default), Leap WebSocket, LeapC, serial IMU")
    p.add_argument("--leap-url", help="Leap WebSocket URL (default ws://127.0.0.1:6437/v6.json)")
    p.add_argument("--serial-port", help="serial IMU port (e.g. /dev/ttyACM0, socket://127.0.0.1:7000)")
    p.add_argument("--user", choices=["sim", "real"], default="sim",
                   help="sim: a simulated user (default); real: a person, with a real --sensor and the space bar")
    p.add_argument("--keyboard", action="store_true",
                   help="space bar in this terminal is an explicit press (on by default with a real sensor)")
    add_bus_arguments(p, " for --device can; after [can] in --config")
    p.add_argument("--node-id", type=int, help="CAN node id of the hand (1-15)")
    p.add_argument("--emulate", action="store_true",
                   help="with --device can: run the emulated hand in this process on the same bus (try the CAN "
                        "path without hardware, e.g. --interface virtual)")
    p.add_argument("--test-port", action="store_true",
                   help="with --device can: the hand on the bus is an emulator (gripdrive sim-hand); drive its test "
                        "port (objects, the simulated user's presses). Implied by --emulate")
    add_view_arguments(p)
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (repeatable)")
    p.set_defaults(func=cmd_run)


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def run_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    if args.features:
        out.setdefault("learner", {})["features"] = args.features
    for flag, section, key in (("interface", "can", "interface"), ("channel", "can", "channel"),
                               ("bitrate", "can", "bitrate"),
                               ("node_id", "can", "node_id"), ("leap_url", "sensor", "leap_url"),
                               ("serial_port", "sensor", "serial_port")):
        value = getattr(args, flag, None)
        if value is not None:
            out.setdefault(section, {})[key] = value
    if getattr(args, "log_ticks", False):
        out.setdefault("loop", {})["log_ticks"] = True
    return out


def cmd_run(args: argparse.Namespace) -> int:
    settings = load_settings(args.config, run_overrides(args))
    if args.fast and (args.sensor != "sim" or args.user == "real"):
        raise UsageError("--fast needs the simulated user and sensor: a person and a real sensor run in real time")
    if (args.emulate or args.test_port) and args.device != "can":
        raise UsageError(f"--{'emulate' if args.emulate else 'test-port'} needs --device can")
    if args.device == "can" and args.user == "sim" and not (args.emulate or args.test_port):
        # The simulated user's presses and objects go through an emulator's test port (SIM frames), which a
        # real hand ignores (firmware_protocol.md §9): its presses would be lost without a word.
        raise UsageError("--device can with the simulated user needs an emulated hand: add --emulate (one in this "
                         "process) or --test-port (gripdrive sim-hand on the bus); a real hand: --user real")
    if args.load is not None and not args.load.exists():
        raise UsageError(f"--load {args.load}: no such file")
    if args.record is not None and args.device != "can":
        raise UsageError(f"--record {args.record}: --device {args.device} has no CAN traffic (--device can)")
    if args.record is not None and not can_log_format_known(args.record):
        raise UsageError(f"--record {args.record}: python-can has no writer for {args.record.suffix or 'no suffix'}"
                         " (.blf, .asc, .log, .csv, .trc, ...)")
    for flag in ("save", "log", "record"):
        check_output_path(f"--{flag}", getattr(args, flag))
    args.view_at = view_address(args)
    from .runner import Run

    run = Run(settings, args)
    return run.execute()


def can_log_format_known(path: Path) -> bool:
    """python-can's logger has a writer for this suffix (its own table, compressed .gz variants too)."""
    from can.io import logger

    suffixes = [s.lower() for s in path.suffixes]
    suffix = suffixes[-2] if suffixes and suffixes[-1] == ".gz" and len(suffixes) > 1 else (suffixes or [""])[-1]
    writers = getattr(logger, "MESSAGE_WRITERS", None)
    return writers is None or suffix in writers  # an older python-can: its Logger says at start-up


def check_output_path(flag: str, path: Path | None) -> None:
    """Found before the first tick: a file to write must go into an existing, writable directory."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a directory, not a file")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{flag} {path}: no directory {parent}")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{flag} {path}: directory {parent} is not writable")


# ----- entry point ----------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="gripdrive", description="Driver layer for prosthetic grip controllers, "
                           "with an online grip-preference learner (SARSA(λ), Spatial Interface Valuing).")
    parser.add_argument("--version", action="version", version=f"gripdrive {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    add_run_parser(sub)
    for add in _extra_parsers():
        add(sub)
    return parser


def _extra_parsers() -> list[Callable[[Any], None]]:
    """Sub-commands defined next to the code they drive (imported lazily when run)."""
    from . import cli_tools

    return cli_tools.PARSERS


def _version() -> str:
    from .. import __version__

    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING - 10 * getattr(args, "verbose", 0),
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, UsageError, SensorError) as e:
        print(f"gripdrive {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeFailure as e:
        print(f"gripdrive {args.command}: {e}", file=sys.stderr)
        return EXIT_RUNTIME
    except KeyboardInterrupt:  # before the run's own handlers were installed (during start-up)
        print(f"gripdrive {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of our output went away (| head): not an error of ours
        sys.stderr.close()
        return 0
