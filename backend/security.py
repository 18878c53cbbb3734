"""Security headers on every response, CORS (closed unless CORS_ORIGINS is set), and the
boundary checks of every request (control characters, JSON depth and size, list parameters)."""

from __future__ import annotations

import json
import re
from collections.abc import Awaitable, Callable
from typing import Any
from urllib.parse import parse_qsl

from fastapi import FastAPI, Request, Response
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.auth import CSRF_HEADER, SHARE_HEADER
from backend.config import Settings

# The built frontend loads only its own script and style files. Plotly's WebGL traces (regl)
# compile shader wrappers with `Function(...)`, hence 'unsafe-eval'; Plotly sets style
# attributes, hence style 'unsafe-inline'. No inline or foreign scripts can run.
APP_CSP = ("default-src 'self'; script-src 'self' 'unsafe-eval'; "
           "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
           "connect-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'self'; "
           "form-action 'self'; frame-ancestors 'none'")
# the interactive API docs (/api/v1/docs) load Swagger UI from its CDN with an inline script
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
            "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
            "img-src 'self' data: https://fastapi.tiangolo.com; connect-src 'self'; "
            "object-src 'none'; base-uri 'self'; frame-ancestors 'none'")


def security_headers(settings: Settings, docs_path: str) -> dict[str, str]:
    h = {
        "X-Content-Type-Options": "nosniff",
        "X-Frame-Options": "DENY",
        "Referrer-Policy": "no-referrer",  # share-link URLs never leak through Referer
        "Cross-Origin-Opener-Policy": "same-origin",
        "Permissions-Policy": "camera=(), microphone=(), geolocation=()",
        "Content-Security-Policy": APP_CSP,
    }
    if settings.COOKIE_SECURE:
        h["Strict-Transport-Security"] = "max-age=31536000"
    return h


def install(app: FastAPI, settings: Settings, api_prefix: str) -> None:
    docs_path = f"{api_prefix}/docs"
    base = security_headers(settings, docs_path)
    # added first = inside the headers middleware below: its refusals get the headers too
    app.add_middleware(AllowedMethods, api_prefix=api_prefix)
    app.add_middleware(BoundaryCheck, settings=settings)

    @app.middleware("http")
    async def _headers(request: Request,
                       call_next: Callable[[Request], Awaitable[Response]]) -> Response:
        response = await call_next(request)
        for k, v in base.items():
            response.headers.setdefault(k, v)
        path = request.url.path
        if path.startswith(docs_path):
            response.headers["Content-Security-Policy"] = DOCS_CSP
        if path.startswith(api_prefix + "/") and "cache-control" not in response.headers:
            response.headers["Cache-Control"] = "no-store"
        return response

    origins = settings.cors_origins
    if origins:  # added last = outermost: preflights are answered before anything else
        app.add_middleware(
            CORSMiddleware, allow_origins=origins, allow_credentials=True,
            allow_methods=["GET", "POST", "PATCH", "DELETE", "OPTIONS"],
            allow_headers=["Authorization", "Content-Type", CSRF_HEADER, SHARE_HEADER],
            max_age=600,
        )


# --- the boundary: control characters, JSON depth and size, list parameters -------------------

# C0 controls and DEL: never part of a name, id, e-mail or configuration value (PostgreSQL text
# cannot even hold NUL); refused with 422 in paths, query parameters, JSON strings and keys
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_SURROGATE = re.compile(r"[\ud800-\udfff]")
# comma-separated list parameters: at most this many entries, none twice
LIST_PARAMS = {"fields": 256, "solution_ids": 50}
JSON_TYPES = ("application/json",)


def bad_text(value: str) -> str | None:
    """Why ``value`` cannot be accepted as text (a control character, a lone surrogate)."""
    if m := _CONTROL.search(value):
        return f"control character U+{ord(m.group()):04X} not allowed"
    if m := _SURROGATE.search(value):
        return f"invalid Unicode (lone surrogate U+{ord(m.group()):04X})"
    return None


def json_depth_exceeds(data: bytes | str, limit: int) -> bool:
    """True when the JSON text nests arrays/objects deeper than ``limit`` (scanned without
    parsing, so a 100k-deep document costs one pass and no recursion)."""
    text = data.decode("utf-8", "replace") if isinstance(data, bytes) else data
    depth = 0
    in_str = False
    esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return True
        elif ch in "]}":
            depth -= 1
    return False


def _first_bad_string(doc: Any, where: str) -> tuple[str, str] | None:
    """(field path, reason) of the first key or string value that ``bad_text`` refuses."""
    stack: list[tuple[Any, str]] = [(doc, where)]
    while stack:
        node, path = stack.pop()
        if isinstance(node, str):
            if why := bad_text(node):
                return path, why
        elif isinstance(node, dict):
            for k, v in node.items():
                if why := bad_text(str(k)):
                    return f"{path}.{k!r}", f"key: {why}"
                stack.append((v, f"{path}.{k}"))
        elif isinstance(node, list):
            stack.extend((v, f"{path}[{i}]") for i, v in enumerate(node))
    return None


class BoundaryCheck:
    """ASGI middleware: what no endpoint can store or handle is refused before routing, the same
    way for SQLite and PostgreSQL:

    - control characters / lone surrogates in the URL path (ids) or a query parameter: 422;
    - list parameters (``fields``, ``solution_ids``) with too many or repeated entries: 422;
    - JSON bodies larger than ``MAX_JSON_KB`` (413), nested deeper than ``MAX_JSON_DEPTH``
      (422, no RecursionError), not UTF-8 (422), or with control characters in a key or
      string (422 naming the field ``body.<path>``).
    """

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.max_json_bytes = settings.MAX_JSON_KB * 1024
        self.max_depth = settings.MAX_JSON_DEPTH

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        refusal = self._check_url(scope)
        if refusal is not None:
            await _drain(receive, scope)
            await refusal(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        ctype = headers.get(b"content-type", b"").decode("latin-1").split(";")[0].strip().lower()
        if scope["method"] in ("POST", "PUT", "PATCH") and (
                ctype in JSON_TYPES or ctype.endswith("+json")):
            body, too_big = await _read_body(receive, self.max_json_bytes)
            if too_big:
                await _error(413, "payload_too_large",
                             f"body: JSON bodies are limited to {self.max_json_bytes // 1024} KiB "
                             "(MAX_JSON_KB)", "body", "too large")(scope, receive, send)
                return
            refusal = self._check_json(body)
            if refusal is not None:
                await refusal(scope, receive, send)
                return
            receive = _replay(body, receive)
        await self.app(scope, receive, send)

    def _check_url(self, scope: Scope) -> JSONResponse | None:
        path = scope.get("path", "")
        if why := bad_text(path):
            return _error(422, "validation_error", f"path: {why} in the URL path", "path", why)
        qs = scope.get("query_string", b"").decode("latin-1")
        if not qs:
            return None
        for key, value in parse_qsl(qs, keep_blank_values=True):
            field = f"query.{key}"
            if why := (bad_text(key) or bad_text(value)):
                return _error(422, "validation_error", f"{field}: {why}", field, why)
            if key in LIST_PARAMS:
                items = [x.strip() for x in value.split(",") if x.strip()]
                limit = LIST_PARAMS[key]
                if (dup := _first_repeated(items)) is not None:
                    why = f"{dup!r} named twice"
                    return _error(422, "validation_error", f"{field}: {why}", field, why)
                if len(items) > limit:
                    why = f"{len(items)} entries, at most {limit} allowed"
                    return _error(422, "validation_error", f"{field}: {why}", field, why)
        return None

    def _check_json(self, body: bytes) -> JSONResponse | None:
        if not body:
            return None
        if json_depth_exceeds(body, self.max_depth):
            why = f"nested deeper than {self.max_depth} levels (MAX_JSON_DEPTH)"
            return _error(422, "validation_error", f"body: {why}", "body", why)
        try:
            doc = json.loads(body.decode("utf-8"))
        except UnicodeDecodeError as exc:
            why = f"not UTF-8 (byte {exc.start})"
            return _error(422, "validation_error", f"body: {why}", "body", why)
        except ValueError:
            return None  # FastAPI reports invalid JSON (422 json_invalid, with the position)
        if bad := _first_bad_string(doc, "body"):
            field, why = bad
            return _error(422, "validation_error", f"{field}: {why}", field, why)
        return None


def _first_repeated(items: list[str]) -> str | None:
    seen: set[str] = set()
    for x in items:
        if x in seen:
            return x
        seen.add(x)
    return None


def _error(status: int, code: str, message: str, field: str, why: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"error": {
        "code": code, "message": message,
        "details": [{"file": None, "line": None, "epoch": None, "field": field,
                     "message": why}]}})


async def _read_body(receive: Receive, limit: int) -> tuple[bytes, bool]:
    chunks: list[bytes] = []
    n = 0
    while True:
        msg = await receive()
        if msg["type"] == "http.disconnect":
            break
        data = msg.get("body", b"")
        n += len(data)
        if n > limit:
            if msg.get("more_body", False):
                await _drain(receive, {}, limit=16 * limit)
            return b"", True
        chunks.append(data)
        if not msg.get("more_body", False):
            break
    return b"".join(chunks), False


async def _drain(receive: Receive, scope: Scope, limit: int = 1 << 20) -> None:
    """Read what is left of a small body before an early answer (no reset for the client)."""
    headers = dict(scope.get("headers") or [])
    if scope and headers.get(b"content-length", b"0") in (b"0", b"") and \
            b"chunked" not in headers.get(b"transfer-encoding", b""):
        return
    n = 0
    while n <= limit:
        msg = await receive()
        if msg["type"] != "http.request":
            return
        n += len(msg.get("body", b""))
        if not msg.get("more_body", False):
            return


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def again() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return again


class AllowedMethods:
    """ASGI middleware: a request whose API path exists but not for its method gets 405 with an
    ``Allow`` header listing every method of that path (Starlette lists only the first
    matching route's); ``OPTIONS`` on an existing path answers 204 with ``Allow``, on an
    unknown API path 404. The table comes from the app's OpenAPI document. CORS preflights
    never get here when CORS_ORIGINS is set (CORSMiddleware answers them)."""

    def __init__(self, app: ASGIApp, api_prefix: str) -> None:
        self.app = app
        self.api_prefix = api_prefix.rstrip("/") + "/"
        self._table: list[tuple[re.Pattern[str], set[str]]] | None = None

    def _methods_table(self, app: Any) -> list[tuple[re.Pattern[str], set[str]]]:
        if self._table is None:
            table = []
            for path, item in app.openapi().get("paths", {}).items():
                rx = "".join(
                    ("[^/]+" if ":" not in part else ".+") if i % 2 else re.escape(part)
                    for i, part in enumerate(re.split(r"\{([^}]*)\}", path)))
                methods = {m.upper() for m in item if m in (
                    "get", "put", "post", "delete", "patch", "head", "options", "trace")}
                table.append((re.compile(rx), methods))
            self._table = table
        return self._table

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "") if scope["type"] == "http" else ""
        if not path.startswith(self.api_prefix) or scope.get("app") is None:
            await self.app(scope, receive, send)
            return
        allowed: set[str] = set()
        for rx, methods in self._methods_table(scope["app"]):
            if rx.fullmatch(path):
                allowed |= methods
        method = scope["method"]
        if method in allowed or (not allowed and method != "OPTIONS"):
            await self.app(scope, receive, send)
            return
        await _drain(receive, scope)
        if not allowed:
            await _error(404, "not_found", f"no API endpoint {path}", "path",
                         "not found")(scope, receive, send)
            return
        allow = ", ".join(sorted(allowed | {"OPTIONS"}))
        if method == "OPTIONS":
            await Response(status_code=204, headers={"Allow": allow})(scope, receive, send)
            return
        resp = _error(405, "method_not_allowed",
                      f"{method} is not allowed on {path} (allowed: {allow})", "method",
                      "not allowed")
        resp.headers["Allow"] = allow
        await resp(scope, receive, send)
