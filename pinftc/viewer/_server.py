"""meshcat's ZMQ/websocket server, bound to the loopback interface only.

``python -m pinftc.viewer._server --port N --zmq-port M --parent-pid P`` runs meshcat's own
``ZMQWebSocketBridge`` with two changes: its tornado HTTP/websocket listener binds
127.0.0.1 (meshcat's ``app.listen(port)`` binds every interface), and the search for a
free port starts at ``--port``/``--zmq-port``. The ZMQ socket already binds the bridge's
host (127.0.0.1). The server exits when its parent process disappears, so a killed
``pinftc view`` leaves no orphan. It prints ``zmq_url=...`` and ``web_url=...`` lines,
like meshcat's own server.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from typing import Any

import tornado.ioloop
import tornado.web
from meshcat.servers import zmqserver

LOOPBACK = "127.0.0.1"
"""The only address the server listens on."""

__all__ = ["LOOPBACK", "LoopbackApplication", "LoopbackBridge", "main"]


class LoopbackApplication(tornado.web.Application):
    """A tornado application whose ``listen`` always binds the loopback interface."""

    def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
        """Listen on 127.0.0.1:``port`` whatever address is asked for."""
        return super().listen(port, address=LOOPBACK, **kwargs)


class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
    """meshcat's bridge with its web server on 127.0.0.1 only."""

    def make_app(self) -> tornado.web.Application:
        """The routes of meshcat's server, served by :class:`LoopbackApplication`."""
        return LoopbackApplication(
            [
                (
                    r"/static/(.*)",
                    zmqserver.StaticFileHandlerNoCache,
                    {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML},
                ),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ]
        )


def main(argv: list[str] | None = None) -> int:
    """Run the loopback server until interrupted or orphaned."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--port", type=int, default=zmqserver.DEFAULT_FILESERVER_PORT)
    parser.add_argument("--zmq-port", type=int, default=zmqserver.DEFAULT_ZMQ_PORT)
    parser.add_argument("--parent-pid", type=int, default=0)
    args = parser.parse_args(argv)
    # find_available_port() starts at these module constants (read at call time).
    zmqserver.DEFAULT_FILESERVER_PORT = args.port
    zmqserver.DEFAULT_ZMQ_PORT = args.zmq_port
    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    if args.parent_pid:

        def check_parent() -> None:
            if os.getppid() != args.parent_pid:
                bridge.ioloop.stop()

        tornado.ioloop.PeriodicCallback(check_parent, 500).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
