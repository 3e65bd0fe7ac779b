"""`groundplan serve`: the full-screen console (console.tui) in a web browser, by textual-serve.

Owns the web face's setup only: the command each browser tab runs (this Python's `groundplan tui`
on the chosen world, so a tab is the same app as the terminal's), and the address served,
127.0.0.1 unless the operator names another. No reasoning happens here; the app is the TUI's.
"""

from __future__ import annotations

import asyncio
import shlex
import signal
import sys

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "app_command", "public_url", "serve"]

DEFAULT_HOST = "127.0.0.1"   # loopback: reachable from another machine only when told so
DEFAULT_PORT = 8000
# How long Ctrl-C waits for the open tabs' connections before it closes them (each tab's app is
# then told to quit). aiohttp's own 60 s made Ctrl-C with one tab open take 22 s.
SHUTDOWN_SECONDS = 1.0


def app_command(world: str) -> str:
    """The shell command textual-serve starts for each browser tab (quoted: a world may be any
    file name)."""
    return shlex.join([sys.executable, "-m", "console.cli", "tui", "--world", world])


def public_url(host: str, port: int) -> str:
    """The address the page tells the browser to open its terminal's websocket at: the host as
    given (an IPv6 address in brackets), for a browser on the same machine or one that reaches
    the host by that name."""
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}"


def serve(world: str = "office", *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
          url: str | None = None) -> int:
    """Serve the console until Ctrl-C (or SIGTERM); 0 then. ``url`` is the address browsers
    use when it is not ``http://HOST:PORT`` (a proxy, or a host bound to every interface).

    Raises
    ------
    OSError
        When the address cannot be bound (in use, not this machine's): the command line's
        exit 2, with the reason.
    """
    from aiohttp import web
    from textual_serve.server import Server

    server = Server(app_command(world), host=host, port=port,
                    title=f"groundplan on {world}", public_url=url or public_url(host, port))
    # Server.serve as textual-serve writes it, but with a short shutdown (SHUTDOWN_SECONDS).
    server.initialize_logging()
    loop = asyncio.new_event_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, server.request_exit)
    web.run_app(server._make_app(), host=host, port=port, handle_signals=False, loop=loop,
                print=lambda *args: None, shutdown_timeout=SHUTDOWN_SECONDS)
    return 0
