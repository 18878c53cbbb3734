"""One error envelope for every 4xx/5xx: {"error": {"code", "message", "details": [...]}}."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from fusion.errors import ConfigError, FusionError, InputFormatError, ProcessingError

log = logging.getLogger(__name__)

DETAIL_KEYS = ("file", "line", "epoch", "field", "message")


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


def register(app: FastAPI) -> None:
    @app.exception_handler(AppError)
    async def _app(_: Request, exc: AppError) -> JSONResponse:
        return envelope(exc.status, body(exc.code, exc.message, exc.details), exc.headers)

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
        return JSONResponse(status_code=exc.status_code,
                            content={"error": body(_http_code(exc.status_code), str(exc.detail))},
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _internal(_: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error")
        return envelope(500, body("internal_error", "internal server error"))
