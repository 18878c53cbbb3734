"""Security headers on every response, CORS (closed unless CORS_ORIGINS is set)."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import FastAPI, Request, Response
from fastapi.middleware.cors import CORSMiddleware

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
