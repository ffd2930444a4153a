"""Shared set-up of the web-app tests: the real uvicorn server on a free port, in a thread."""

from __future__ import annotations

import contextlib
import threading
import time

import pytest


@contextlib.contextmanager
def running_server(work_root: str, **kwargs):
    """Serve the app on 127.0.0.1 (port 0 picks a free one) until the block ends.

    Yields ``(port, store)``; the server is stopped and the session store closed on exit, also on failure.
    ``kwargs`` go to :func:`rig2wave.ui.app.make_server` (e.g. ``limits``)."""
    from rig2wave.ui.app import bound_port, make_server

    srv, store = make_server("127.0.0.1", 0, work_root=work_root, **kwargs)
    t = threading.Thread(target=srv.run, daemon=True)
    t.start()
    try:
        deadline = time.monotonic() + 10.0
        while not srv.started and time.monotonic() < deadline:
            time.sleep(0.05)
        assert srv.started, "the UI server did not start within 10 s"
        yield bound_port(srv), store
    finally:
        srv.should_exit = True
        t.join(10)
        store.close()


@pytest.fixture(scope="session")
def serve_ui():
    """:func:`running_server`, as a fixture (module-scoped fixtures of the test files use it)."""
    return running_server
