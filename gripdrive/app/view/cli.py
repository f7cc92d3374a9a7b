"""``run --view [HOST:]PORT`` and ``gripdrive view RUN.jsonl``: the flags, their checks at start-up, and the
replay command (the same page for a finished run, from its log, with no device)."""

from __future__ import annotations

import argparse
import asyncio
import json
import secrets
import signal
import sys
from pathlib import Path
from typing import Any

from ..errors import RuntimeFailure, UsageError

DEFAULT_ADDRESS = "127.0.0.1:8750"


def add_view_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--view", nargs="?", const=DEFAULT_ADDRESS, metavar="[HOST:]PORT",
                   help=f"serve the clinician's page (default address {DEFAULT_ADDRESS}; port 0: any free one)")
    p.add_argument("--view-token", metavar="TOKEN",
                   help="the page's token; needed for an address other than loopback ('generate': make one and "
                        "print it once)")


def view_address(args: argparse.Namespace) -> tuple[str, int, str] | None:
    """(host, port, token) from the flags, checked before anything starts; None without --view."""
    if getattr(args, "view", None) is None:
        if getattr(args, "view_token", None):
            raise UsageError("--view-token needs --view")
        return None
    try:
        import aiohttp  # noqa: F401
    except ImportError:
        raise UsageError("--view needs aiohttp: pip install 'gripdrive[view]'") from None
    from .server import is_loopback, parse_address

    try:
        host, port = parse_address(args.view)
    except ValueError as e:
        raise UsageError(f"--view {e}") from None
    token = args.view_token
    if token == "generate":
        token = secrets.token_urlsafe(18)
    elif token is not None and (len(token) < 12 or not token.isprintable() or " " in token):
        raise UsageError("--view-token: at least 12 printable characters, no spaces (or 'generate')")
    if token is None:
        if not is_loopback(host):
            raise UsageError(f"--view {args.view}: an address other than loopback needs --view-token TOKEN "
                             "(or --view-token generate)")
        token = secrets.token_urlsafe(18)  # loopback: the page carries it; nobody needs to type it
    return host, port, token


def announce(url: str) -> None:
    print(f"view: {url}", file=sys.stderr, flush=True)


# ----- gripdrive view RUN.jsonl ----------------------------------------------------------------------------
def add_parser(sub) -> None:  # type: ignore[no-untyped-def]
    p = sub.add_parser("view", help="serve the clinician's page for a finished run, from its log",
                       description="The page run --view serves, for a run log (JSON Lines) written by --log.")
    p.add_argument("log", type=Path, help="the run's log (run --log FILE)")
    p.add_argument("--learner", type=Path, help="the run's saved learner (run --save FILE), to show its values")
    add_view_arguments(p)
    p.set_defaults(func=cmd_view, view=DEFAULT_ADDRESS)


def read_log(path: Path) -> list[dict[str, Any]]:
    """The log's records; one line for a file that is not a gripdrive run log."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{path}: cannot read: {e}") from None
    records = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            raise UsageError(f"{path}:{n}: not JSON (a run log is JSON Lines from run --log)") from None
        if not isinstance(rec, dict):
            raise UsageError(f"{path}:{n}: a record must be a JSON object")
        records.append(rec)
    return records


def cmd_view(args: argparse.Namespace) -> int:
    from ...config import ConfigError, Settings
    from ...task import Task
    from .model import ViewModel

    address = view_address(args)
    assert address is not None

    def task_for(settings: dict[str, Any]) -> Task:
        try:
            return Task(Settings.model_validate(settings or {}).task.spec())
        except Exception as e:  # pydantic's ValidationError, a bad spec: one line
            raise ConfigError(f"{args.log}: its run record's settings: {str(e).splitlines()[0]}") from None

    try:
        model = ViewModel.from_log(read_log(args.log), task_for)
    except ValueError as e:
        raise UsageError(f"{args.log}: {e}") from None
    if args.learner is not None:
        from ...learner import LearnerFileError, load

        try:
            model.agent = load(args.learner)
        except (LearnerFileError, OSError) as e:
            raise UsageError(f"--learner {args.learner}: {e}") from None
    return asyncio.run(_serve(model, *address))


async def _serve(model: Any, host: str, port: int, token: str) -> int:
    from .server import ViewServer

    server = ViewServer(model, None, host, port, token)
    try:
        announce(await server.start())
    except OSError as e:
        raise RuntimeFailure(f"--view {host}:{port}: {e.strerror or e}") from None
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    try:
        await stop.wait()
    finally:
        await server.stop()
    return 0
