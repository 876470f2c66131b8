"""The ``qft shape`` server: a Bokeh server on 127.0.0.1, websockets from the served origin only.

- binds ``127.0.0.1`` only (never a public interface);
- the websocket origin allowlist is exactly ``127.0.0.1:PORT`` and
  ``localhost:PORT`` (``BOKEH_ALLOW_WS_ORIGIN`` is ignored: a page served by
  another site cannot drive the shaper);
- BokehJS is served by the server itself from the installed package (no CDN);
- SIGINT and SIGTERM stop the server cleanly (the IO loop ends, the port is
  released); the only file written is the spec the user saves.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["make_application", "serve", "show_in_notebook", "APP_PATH", "free_port", "check_port", "ShapeServer"]

#: URL path of the page.
APP_PATH = "/shape"
HOST = "127.0.0.1"


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def check_port(port: int) -> None:
    """Raise :class:`OSError` when ``127.0.0.1:port`` cannot be bound (tested on a socket closed again,
    so that a refusal leaves no socket behind)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((HOST, port))


def make_application(spec: str, out: str | None = None, on_saved: Callable[[str], None] | None = None,
                     pages: list | None = None) -> Any:
    """The Bokeh ``Application`` of the page for ``spec``: the spec and its bounds are loaded once.

    Each browser session gets its own :class:`~qft.shape.model.ShapeModel`
    (its own undo history) over the shared problem and bounds.  ``pages``,
    when given, collects each session's :class:`~qft.shape.app.ShapePage`.
    """
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler

    from ..bounds import compute_bounds
    from ..spec import load
    from .model import ShapeModel

    problem, design = load(spec)
    bounds = compute_bounds(problem)
    ShapeModel(problem, design, source=spec, bounds=bounds)      # refuse a spec the page cannot start from, now

    def modify(doc):
        from .app import build_document

        page = build_document(doc, lambda: ShapeModel(problem, design, source=spec, bounds=bounds), out=out,
                              on_saved=on_saved)
        if pages is not None:
            pages.append(page)

    return Application(FunctionHandler(modify))


class ShapeServer:
    """The server of one spec: ``url``, ``port``; :meth:`run` serves until :meth:`stop` (or a signal).

    The spec is loaded (and refused, with its message) when the object is
    made; the Bokeh server is created in the thread that runs its IO loop.
    """

    def __init__(self, spec: str, port: int = 0, out: str | None = None,
                 on_saved: Callable[[str], None] | None = None, pages: list | None = None):
        os.environ.pop("BOKEH_ALLOW_WS_ORIGIN", None)      # the allowlist below is the only one
        if port:
            check_port(port)
        self.app = make_application(spec, out=out, on_saved=on_saved, pages=pages)
        self.port = port or free_port()
        self.url = f"http://{HOST}:{self.port}{APP_PATH}"
        self.io_loop: Any = None
        self.server: Any = None
        self._ready = threading.Event()
        self._stopped = threading.Event()
        self._error: BaseException | None = None

    def stop(self) -> None:
        """Stop the server and its IO loop (callable from any thread)."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        if self.io_loop is None:
            return

        def halt():
            self.server.stop()
            self.io_loop.stop()

        self.io_loop.add_callback(halt)

    def _start(self) -> None:
        import asyncio

        from bokeh.server.server import Server
        from tornado.ioloop import IOLoop

        asyncio.set_event_loop(asyncio.new_event_loop())
        self.io_loop = IOLoop.current()
        self.server = Server({APP_PATH: self.app}, io_loop=self.io_loop, address=HOST, port=self.port,
                             allow_websocket_origin=[f"{HOST}:{self.port}", f"localhost:{self.port}"],
                             num_procs=1)
        self.server.start()

    def run(self, open_browser: bool = False, on_ready: Callable[[], None] | None = None) -> None:
        """Serve until :meth:`stop`, SIGINT or SIGTERM (handlers installed in the main thread only).

        ``on_ready`` is called once the server listens (the CLI prints the URL then).
        """
        try:
            self._start()
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            raise
        saved = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                saved[sig] = signal.getsignal(sig)
                signal.signal(sig, lambda signum, frame: self.io_loop.add_callback_from_signal(self.stop))
        try:
            if open_browser:
                import webbrowser

                self.io_loop.add_callback(lambda: threading.Thread(target=webbrowser.open, args=(self.url,),
                                                                   daemon=True).start())
            self._ready.set()
            if on_ready is not None:
                on_ready()
            if not self._stopped.is_set():
                self.io_loop.start()
        finally:
            for sig, handler in saved.items():
                signal.signal(sig, handler)
            self.server.unlisten()
            self.io_loop.close(all_fds=False)

    def start_in_thread(self, timeout_s: float = 30.0) -> threading.Thread:
        """Run the server in a daemon thread (tests, notebooks) and wait until it listens; :meth:`stop` ends it."""
        t = threading.Thread(target=self.run, name="qft-shape-server", daemon=True)
        t.start()
        if not self._ready.wait(timeout_s):
            raise RuntimeError("qft shape: the server did not start")
        if self._error is not None:
            raise self._error
        return t


def serve(spec: str, port: int = 0, open_browser: bool = True, out: str | None = None,
          echo: Callable[[str], None] = print) -> None:
    """Start the page for ``spec``, print its URL, block until SIGINT/SIGTERM."""
    logging.getLogger("bokeh").setLevel(logging.WARNING)
    srv = ShapeServer(spec, port=port, out=out, on_saved=lambda p: echo(f"saved {p}"))
    srv.run(open_browser=open_browser,
            on_ready=lambda: echo(f"qft shape: serving {srv.url} (127.0.0.1 only; Ctrl-C stops)"))
    echo("qft shape: stopped")


def show_in_notebook(spec: str, notebook_url: str = "localhost:8888", out: str | None = None) -> Any:
    """Show the page inside Jupyter (BokehJS inlined in the notebook: no CDN)."""
    from bokeh.io import output_notebook, show
    from bokeh.resources import INLINE

    output_notebook(resources=INLINE, hide_banner=True)
    return show(make_application(spec, out=out), notebook_url=notebook_url)
