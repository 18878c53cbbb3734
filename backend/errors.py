"""One error envelope for every 4xx/5xx: {"error": {"code", "message", "details": [...]}}."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy import exc as sa_exc
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from fusion.errors import ConfigError, FusionError, InputFormatError, ProcessingError

log = logging.getLogger(__name__)

DETAIL_KEYS = ("file", "line", "epoch", "field", "message")
# the database is down (connection refused / lost, pool exhausted): 503 with this Retry-After
DB_RETRY_AFTER_S = 5
# a request body not read yet when the database error struck is read (and dropped) up to this
# many bytes beyond MAX_UPLOAD_MB before the 503, so the client gets the answer instead of a
# connection reset; a larger one is not read and the connection is closed after the answer
DRAIN_SLACK_BYTES = 1 << 20
BODY_DONE = "fieldrun.body_done"
BODY_PARSE_ERROR = "There was an error parsing the body"


class AppError(Exception):
    """An error the API reports as is (status, code, message, details)."""

    def __init__(self, status: int, code: str, message: str,
                 details: list[dict[str, Any]] | None = None,
                 headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.headers = headers
        self.status = status
        self.code = code
        self.message = message
        self.details = [normalise_detail(d) for d in (details or [])]


def not_found(what: str, ident: str) -> AppError:
    return AppError(404, "not_found", f"{what} {ident!r} not found")


def conflict(message: str) -> AppError:
    return AppError(409, "conflict", message)


def normalise_detail(d: dict[str, Any]) -> dict[str, Any]:
    out = {k: d.get(k) for k in DETAIL_KEYS}
    out["message"] = str(out["message"] or "")
    return out


def body(code: str, message: str, details: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    return {"code": code, "message": message,
            "details": [normalise_detail(d) for d in (details or [])]}


def fusion_error_body(exc: FusionError, prefix: str = "") -> dict[str, Any]:
    """The inner error object for an exception of the numerical core."""
    if isinstance(exc, InputFormatError):
        return body("input_format", str(exc), [exc.to_dict()])
    if isinstance(exc, ConfigError):
        d = exc.to_dict()
        d["field"] = f"{prefix}{exc.key}"
        return body("config_error", f"{prefix}{exc}", [d])
    if isinstance(exc, ProcessingError):
        return body("processing_error", str(exc), [exc.to_dict()])
    return body("fusion_error", str(exc))


def envelope(status: int, inner: dict[str, Any],
             headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content={"error": inner}, headers=headers)


def _http_code(status: int) -> str:
    return {400: "bad_request", 404: "not_found", 405: "method_not_allowed", 409: "conflict",
            413: "payload_too_large", 415: "unsupported_media_type"}.get(status, "http_error")


def is_database_unavailable(exc: BaseException) -> bool:
    """A connection-level failure of the database (not a bad statement or a constraint)."""
    if isinstance(exc, sa_exc.OperationalError | sa_exc.InterfaceError | sa_exc.TimeoutError):
        return True
    return isinstance(exc, sa_exc.DBAPIError) and bool(exc.connection_invalidated)


class BodyTracker:
    """ASGI middleware: marks in the scope when the request body has been read to its end, so
    an error handler knows whether the rest of the body can still be drained."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        has_body = (headers.get(b"content-length", b"0") not in (b"0", b"")
                    or b"chunked" in headers.get(b"transfer-encoding", b"").lower())
        scope[BODY_DONE] = not has_body

        async def tracked() -> Message:
            msg = await receive()
            if msg["type"] == "http.disconnect" or (
                    msg["type"] == "http.request" and not msg.get("more_body", False)):
                scope[BODY_DONE] = True
            return msg

        await self.app(scope, tracked, send)


async def _drain_body(request: Request, limit_bytes: int) -> bool:
    """Read and drop what is left of the request body (at most ``limit_bytes``); True when
    it was read to its end."""
    if request.scope.get(BODY_DONE, True):
        return True
    try:
        declared = int(request.headers.get("content-length", "0"))
    except ValueError:
        declared = 0
    if declared > limit_bytes:
        return False
    n = 0
    while not request.scope.get(BODY_DONE, True):
        msg = await request.receive()
        n += len(msg.get("body", b""))
        if n > limit_bytes:
            return False
    return True


def database_unavailable_response(message: str, drained: bool) -> JSONResponse:
    headers = {"Retry-After": str(DB_RETRY_AFTER_S)}
    if not drained:
        headers["Connection"] = "close"
    return envelope(503, body("database_unavailable", message,
                              [{"field": "database", "message": "not reachable"}]), headers)


def register(app: FastAPI) -> None:
    app.add_middleware(BodyTracker)

    @app.exception_handler(sa_exc.DBAPIError)
    @app.exception_handler(sa_exc.TimeoutError)
    async def _database(request: Request, exc: Exception) -> JSONResponse:
        if not is_database_unavailable(exc):
            return await _internal(request, exc)
        log.warning("database unavailable during %s %s: %s", request.method,
                    request.url.path, str(getattr(exc, "orig", exc)).strip().splitlines()[:1])
        settings = getattr(request.app.state, "settings", None)
        limit = (settings.max_upload_bytes if settings is not None else 0) + DRAIN_SLACK_BYTES
        drained = await _drain_body(request, limit)
        return database_unavailable_response(
            f"the database is not reachable; try again in {DB_RETRY_AFTER_S} s", drained)

    from backend.storage import StorageUnavailableError

    @app.exception_handler(StorageUnavailableError)
    async def _storage(request: Request, exc: Exception) -> JSONResponse:
        log.warning("object store unavailable during %s %s: %s", request.method,
                    request.url.path, exc)
        return envelope(503, body("storage_unavailable", "the object store is not reachable; "
                                  f"try again in {DB_RETRY_AFTER_S} s"),
                        {"Retry-After": str(DB_RETRY_AFTER_S)})

    @app.exception_handler(AppError)
    async def _app(_: Request, exc: AppError) -> JSONResponse:
        headers = exc.headers
        if exc.code == "database_unavailable" and not headers:
            headers = {"Retry-After": str(DB_RETRY_AFTER_S)}
        return envelope(exc.status, body(exc.code, exc.message, exc.details), headers)

    @app.exception_handler(InputFormatError)
    @app.exception_handler(ConfigError)
    @app.exception_handler(ProcessingError)
    async def _fusion(_: Request, exc: FusionError) -> JSONResponse:
        return envelope(422, fusion_error_body(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        details = []
        for e in exc.errors():
            loc = [str(p) for p in e.get("loc", ())]
            details.append({"field": ".".join(loc), "message": e.get("msg", "invalid")})
        first = details[0] if details else {"field": "", "message": "invalid request"}
        msg = f"{first['field']}: {first['message']}"
        return envelope(422, body("validation_error", msg, details))

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400 and str(exc.detail) == BODY_PARSE_ERROR:
            # FastAPI's body that cannot be read (not UTF-8, a broken form): a 422 naming the
            # body, as documented on every operation that takes one
            why = "could not be parsed" + (f" ({exc.__cause__})" if exc.__cause__ else "")
            return envelope(422, body("validation_error", f"body: {why}",
                                      [{"field": "body", "message": why}]))
        return JSONResponse(status_code=exc.status_code,
                            content={"error": body(_http_code(exc.status_code), str(exc.detail))},
                            headers=getattr(exc, "headers", None))

    app.add_exception_handler(Exception, _internal)


async def _internal(_: Request, exc: Exception) -> JSONResponse:
    log.error("unhandled error", exc_info=exc)
    return envelope(500, body("internal_error", "internal server error"))
