"""Starting the clinician's page beside a live run: the model gets the run's live sources, the controls act on
its loop and learner and are written to its log, and the server stops with the run."""

from __future__ import annotations

from contextlib import AsyncExitStack
from typing import Any

from ..errors import RuntimeFailure
from .cli import announce
from .controls import RunControls
from .model import ViewModel
from .server import ViewServer


async def serve_live_view(model: ViewModel, address: tuple[str, int, str], stack: AsyncExitStack, loop: Any,
                          device: Any, sensor: Any, agent: Any, runlog: Any) -> ViewServer:
    model.loop, model.device, model.sensor, model.classifier, model.agent = (
        loop, device, sensor, loop.classifier, agent)

    def log(entry: dict[str, Any]) -> None:
        runlog.write(entry)
        runlog.flush()

    host, port, token = address
    server = ViewServer(model, RunControls(model, loop, agent, log), host, port, token)
    try:
        announce(await server.start())
    except OSError as e:  # the port is taken, the address is not this machine's: found before the first tick
        raise RuntimeFailure(f"--view {host}:{port}: {e.strerror or e}") from None
    stack.push_async_callback(server.stop)
    return server
