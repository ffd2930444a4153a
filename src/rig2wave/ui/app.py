"""The web app's HTTP layer (starlette): one page (static/index.html + app.js, no CDN, no analytics) and a
small JSON API over :class:`rig2wave.ui.workflow.Workspace`. Long work (build, animate, edit) runs on a
background thread per session; the page polls ``/api/job`` for live progress. Every failure the user
caused comes back as ``{"error": one line}`` (HTTP 400/413); anything else as a generic message, with the
traceback only in the server's log.
"""

from __future__ import annotations

import base64
import json
import sys
import threading
import time
import traceback
from pathlib import Path

from rig2wave.errors import InputError, Rig2WaveError, require
from rig2wave.ui.sessions import SessionStore
from rig2wave.ui.workflow import DOWNLOADS, LAYERS, Workspace

STATIC = Path(__file__).resolve().parent / "static"
STATIC_FILES = {"app.js": "text/javascript", "app.css": "text/css"}
COOKIE = "rig2wave_session"


class _TooLarge(InputError):
    pass


def create_app(store: SessionStore, allowed_hosts: list[str] | None = None):
    """The starlette application serving ``store``'s sessions."""
    require("starlette", "ui")
    from starlette.applications import Starlette
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware
    from starlette.requests import Request
    from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
    from starlette.routing import Route

    from rig2wave import runtime

    previews = store.root / "_motion_previews"
    preview_lock = threading.Lock()

    def session(request: Request) -> tuple[str, Workspace]:
        return store.get(request.cookies.get(COOKIE))

    def reply(token: str, content, status: int = 200) -> Response:
        r = content if isinstance(content, Response) else JSONResponse(content, status_code=status)
        r.set_cookie(COOKIE, token, httponly=True, samesite="strict", path="/")
        return r

    def failure(exc: BaseException) -> JSONResponse:
        if isinstance(exc, Rig2WaveError):
            return JSONResponse({"error": str(exc)}, status_code=413 if isinstance(exc, _TooLarge) else 400)
        traceback.print_exception(exc, file=sys.stderr)
        return JSONResponse({"error": f"internal error ({type(exc).__name__}); the server's log has the details"},
                            status_code=500)

    async def body(request: Request, limit: int) -> bytes:
        n = request.headers.get("content-length")
        if n is not None and n.isdigit() and int(n) > limit:
            raise _TooLarge(f"the upload is {int(n) / 1e6:.1f} MB, more than the limit of {limit / 1e6:.0f} MB")
        chunks, size = [], 0
        async for c in request.stream():
            size += len(c)
            if size > limit:
                raise _TooLarge(f"the upload is more than the limit of {limit / 1e6:.0f} MB")
            chunks.append(c)
        return b"".join(chunks)

    async def json_body(request: Request, ws: Workspace) -> dict:
        raw = await body(request, 6 * ws.limits.max_upload_bytes)
        try:
            data = json.loads(raw or b"{}")
        except ValueError:
            raise InputError("the request is not valid JSON") from None
        if not isinstance(data, dict):
            raise InputError("the request must be a JSON object")
        return data

    def decode_layers(data: dict) -> dict[str, bytes | None]:
        out: dict[str, bytes | None] = {}
        for k, v in (data.get("layers") or {}).items():
            if k not in LAYERS or not isinstance(v, str):
                raise InputError(f"unknown layer {k!r}")
            out[k] = _data_url(v, k)
        return out

    def start(ws: Workspace, kind: str, work) -> dict:
        with ws.lock:
            if ws.progress.state == "running":
                raise InputError(f"a {ws.progress.kind} is still running; wait for it to finish")
            p = ws.progress
            p.state, p.kind, p.stage, p.n, p.total, p.message, p.result = "running", kind, "starting", 0, 0, "", {}
            p.started = time.time()

        def on_step(desc: str, n: int, total: int | None) -> None:
            p.stage, p.n, p.total = desc, n, total or 0

        def run() -> None:
            try:
                with runtime.output(progress=False, quiet=True), runtime.observe(on_step):
                    p.result = work(lambda s: on_step(s, 0, 0))
                p.state, p.stage = "done", "done"
            except BaseException as exc:  # noqa: BLE001 - every failure becomes a message in the page
                r = failure(exc)
                p.message = json.loads(r.body)["error"]
                p.state = "error"
            finally:
                ws.touched = time.time()

        threading.Thread(target=run, name=f"rig2wave-ui-{kind}", daemon=True).start()
        return p.to_dict()

    def guarded(handler):
        """A route of the session's work folder: ``handler(request, ws)`` returns the payload; every failure
        becomes a one-line message in the page (``failure``), never a stack trace."""
        async def route(request: Request):
            token, ws = session(request)
            try:
                return reply(token, await handler(request, ws))
            except BaseException as exc:  # noqa: BLE001 - every failure becomes a message in the page
                return reply(token, failure(exc))
        return route

    # ------------------------------------------------------------------ routes
    async def index(request: Request):
        token, _ = session(request)
        return reply(token, HTMLResponse((STATIC / "index.html").read_text()))

    async def static(request: Request):
        name = request.path_params["name"]
        if name not in STATIC_FILES:
            return JSONResponse({"error": "not found"}, status_code=404)
        return FileResponse(STATIC / name, media_type=STATIC_FILES[name])

    @guarded
    async def api_drawing(request: Request, ws):
        if request.query_params.get("example"):
            return ws.set_drawing(None, example=True)
        data = await body(request, ws.limits.max_upload_bytes)
        return ws.set_drawing(data)

    @guarded
    async def api_image(request: Request, ws):
        name = request.path_params["name"]
        if name in LAYERS:
            return Response(ws.layer_png(name), media_type="image/png")
        if name in ("image", "image_nc", "drawing", "turntable") and (ws.folder / f"{name}.png").is_file():
            return FileResponse(ws.folder / f"{name}.png", media_type="image/png",
                                headers={"Cache-Control": "no-store"})
        raise InputError(f"no image {name!r} yet")

    async def api_motions(request: Request):
        from rig2wave.motion import list_motions

        token, _ = session(request)
        return reply(token, {"motions": [{"name": n, "description": d} for n, d in list_motions()]})

    async def api_motion_preview(request: Request):
        from rig2wave.motion import list_motions

        token, _ = session(request)
        name = request.path_params["name"]
        if name not in dict(list_motions()):
            return reply(token, JSONResponse({"error": f"unknown motion {name!r}"}, status_code=404))
        path = previews / f"{name}.gif"
        if not path.is_file():
            def make():
                from rig2wave.motion import MotionConfig, load_source, reference_skeleton, retarget
                from rig2wave.motion.preview import write_previews

                sk = reference_skeleton()
                cfg = MotionConfig()
                with runtime.output(progress=False, quiet=True):
                    write_previews(previews / name, [(name, retarget(load_source(name, cfg), sk, cfg))], sk, size=128)
                (previews / name / f"{name}.gif").replace(path)
            with preview_lock:
                if not path.is_file():
                    from starlette.concurrency import run_in_threadpool

                    await run_in_threadpool(make)
        return reply(token, FileResponse(path, media_type="image/gif"))

    @guarded
    async def api_bvh(request: Request, ws):
        return ws.set_bvh(await body(request, ws.limits.max_upload_bytes))

    @guarded
    async def api_build(request: Request, ws):
        data = await json_body(request, ws)
        layers, joints = decode_layers(data), data.get("joints")
        return start(ws, "build", lambda stage: {"character": ws.build(joints, layers, stage)})

    @guarded
    async def api_animate(request: Request, ws):
        data = await json_body(request, ws)
        layers, joints = decode_layers(data), data.get("joints")
        try:
            size = int(data.get("size", 256))
            fps = None if data.get("fps") in (None, "", 0) else float(data["fps"])
            end = None if data.get("frames") in (None, "", 0) else int(data["frames"])
        except (TypeError, ValueError):
            raise InputError("size, fps and frames must be numbers") from None
        motion, dyn = str(data.get("motion", "wave")), str(data.get("dynamics", "soft"))

        def work(stage):
            info = ws.build(joints, layers, stage)
            stage("animate")
            return {"character": info, "animation": ws.animate(motion, size, fps, dyn, end)}
        return start(ws, "animation", work)

    @guarded
    async def api_edit(request: Request, ws):
        data = await json_body(request, ws)
        png = _data_url(str(data.get("drawing", "")), "edited drawing")
        return start(ws, "edit", lambda stage: {"edit": ws.edit(png)})

    async def api_job(request: Request):
        token, ws = session(request)
        return reply(token, ws.progress.to_dict())

    @guarded
    async def api_download(request: Request, ws):
        name = request.path_params["name"]
        if name not in DOWNLOADS:
            raise InputError(f"no such download {name!r}")
        path, mime = ws.download(name)
        return FileResponse(path, media_type=mime, filename=f"rig2wave-{name}",
                            content_disposition_type="inline" if name == "video.mp4" else "attachment",
                            headers={"Cache-Control": "no-store"})

    routes = [
        Route("/", index), Route("/static/{name}", static),
        Route("/api/drawing", api_drawing, methods=["POST"]), Route("/api/image/{name}.png", api_image),
        Route("/api/motions", api_motions), Route("/api/motion_preview/{name}.gif", api_motion_preview),
        Route("/api/bvh", api_bvh, methods=["POST"]), Route("/api/build", api_build, methods=["POST"]),
        Route("/api/animate", api_animate, methods=["POST"]), Route("/api/edit", api_edit, methods=["POST"]),
        Route("/api/job", api_job), Route("/api/download/{name}", api_download),
    ]
    middleware = [Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts)] if allowed_hosts else []
    return Starlette(routes=routes, middleware=middleware)


def _data_url(v: str, what: str) -> bytes:
    """The bytes of a ``data:image/png;base64,...`` URL sent by the page."""
    head, _, b64 = v.partition(",")
    if not head.startswith("data:") or ";base64" not in head:
        raise InputError(f"the {what} must be sent as a base64 data URL")
    try:
        return base64.b64decode(b64, validate=True)
    except ValueError:
        raise InputError(f"the {what} is not valid base64") from None


def make_server(host: str = "127.0.0.1", port: int = 7860, ttl_s: float = 3600.0, work_root: str | None = None,
                limits=None):
    """(uvicorn.Server, SessionStore) for the app; ``server.run()`` serves until ``server.should_exit``.
    On a loopback address only loopback Host headers are accepted (no DNS rebinding)."""
    uvicorn = require("uvicorn", "ui")
    store = SessionStore(work_root, ttl_s=ttl_s, limits=limits)
    loopback = host in ("127.0.0.1", "localhost", "::1")
    app = create_app(store, allowed_hosts=["127.0.0.1", "localhost", "[::1]"] if loopback else None)
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False, lifespan="off")
    return uvicorn.Server(config), store


def bound_port(server) -> int:
    """The port a started uvicorn server listens on (port 0 picks one)."""
    return int(server.servers[0].sockets[0].getsockname()[1])


def serve(host: str = "127.0.0.1", port: int = 7860, ttl_s: float = 3600.0, work_root: str | None = None,
          limits=None, ready=None) -> None:
    """Run the app until interrupted; a janitor thread removes idle sessions, and every session folder is
    removed on exit. ``ready``: called with the bound port once the server listens."""
    server, store = make_server(host, port, ttl_s, work_root, limits)
    stop = threading.Event()

    def janitor() -> None:
        while not stop.wait(min(60.0, max(1.0, ttl_s / 4))):
            store.cleanup()

    threading.Thread(target=janitor, name="rig2wave-ui-janitor", daemon=True).start()
    if ready is not None:
        orig = server.startup

        async def startup(sockets=None):
            await orig(sockets)
            ready(bound_port(server))
        server.startup = startup
    try:
        server.run()
    finally:
        stop.set()
        store.close()
