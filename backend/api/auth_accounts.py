"""Accounts: sign-in / sign-out (session cookie + CSRF token), me, users (admin), API tokens."""

from __future__ import annotations

import logging
from datetime import UTC, datetime, timedelta

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend import auth
from backend.api.deps import DbDep, SettingsDep, err
from backend.auth import AdminUser, AnyPrincipal, CurrentUser
from backend.errors import AppError, conflict, not_found
from backend.models import ApiToken, AuthSession, PasswordReset, User

log = logging.getLogger(__name__)
router = APIRouter(prefix="/auth", tags=["auth"])
API_AUTH = "/api/v1/auth"


class LoginBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    email: str = Field(max_length=254)
    password: str = Field(max_length=1024)


class UserPublic(BaseModel):
    id: str
    email: str
    is_admin: bool
    created_at: datetime


class Me(BaseModel):
    mode: str
    user: UserPublic | None
    via: str = Field(description="local | session | token | link")
    read_only: bool
    link: dict[str, str] | None = Field(None, description="{object_type, object_id} of the "
                                        "X-Share-Token, when signed in through a link")


class LoginResult(BaseModel):
    user: UserPublic
    csrf_token: str = Field(description="send as X-CSRF-Token on POST/PATCH/DELETE "
                            "(also in the fr_csrf cookie)")
    expires_in_s: float


class UserCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    email: str = Field(max_length=254)
    password: str = Field(max_length=1024)
    is_admin: bool = False


class UserList(BaseModel):
    items: list[UserPublic]


class PasswordChange(BaseModel):
    model_config = ConfigDict(extra="forbid")
    current_password: str = Field(max_length=1024)
    new_password: str = Field(max_length=1024)


class ResetLink(BaseModel):
    user_id: str
    token: str = Field(description="the one-time secret: shown once; give the user the link "
                       "/#/reset?token=<token> (out of band)")
    path: str = Field(description="the dashboard route that completes the reset")
    expires_at: datetime


class ResetComplete(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: str = Field(min_length=1, max_length=200)
    new_password: str = Field(max_length=1024)


class PasswordChanged(BaseModel):
    sessions_ended: int = Field(description="browser sessions signed out (a change: all but "
                                "the caller's; a completed reset: all)")
    tokens_revoked: int = Field(default=0, description="API tokens revoked (a completed reset "
                                "revokes all of the user's tokens; a change keeps them)")


class TokensRevoked(BaseModel):
    tokens_revoked: int


class TokenCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(default="token", max_length=200)
    read_only: bool = False
    expires_in_days: int | None = Field(
        default=None, ge=1, le=auth.TOKEN_MAX_DAYS,
        description=f"lifetime in days (1-{auth.TOKEN_MAX_DAYS}); null: no expiry")


class TokenPublic(BaseModel):
    id: str
    name: str
    read_only: bool
    created_at: datetime
    last_used_at: datetime | None
    revoked_at: datetime | None
    expires_at: datetime | None = Field(description="null: never expires")


class TokenCreated(TokenPublic):
    token: str = Field(description="the secret: shown once, send as 'Authorization: Bearer ...'")


class TokenList(BaseModel):
    items: list[TokenPublic]


def _accounts_only(settings: SettingsDep) -> None:
    if settings.AUTH_MODE != "accounts":
        raise conflict("AUTH_MODE=local: single-user mode, no accounts, sign-in or tokens")


def _user_public(u: User) -> UserPublic:
    return UserPublic(id=u.id, email=u.email, is_admin=u.is_admin, created_at=u.created_at)


def _token_public(t: ApiToken) -> TokenPublic:
    return TokenPublic(id=t.id, name=t.name, read_only=t.read_only, created_at=t.created_at,
                       last_used_at=t.last_used_at, revoked_at=t.revoked_at,
                       expires_at=t.expires_at)


def _set_cookie(response: Response, settings: SettingsDep, key: str, value: str,
                http_only: bool) -> None:
    response.set_cookie(key, value, max_age=int(settings.SESSION_TTL_S), path="/",
                        httponly=http_only, samesite="lax", secure=settings.COOKIE_SECURE)


@router.post("/login", response_model=LoginResult, responses=err(401, 409, 422, 429))
@auth.public
def login(body: LoginBody, response: Response, db: DbDep, settings: SettingsDep,
          request: Request) -> LoginResult:
    """Sign in. Failed attempts slow down the source address and, for clients that have not
    signed in to this account before, the account (exponential back-off, at most 60 s / 300 s;
    429 with Retry-After); a client holding the account's device cookie (set by an earlier
    sign-in) is throttled on its own, so others' failures never lock the owner out."""
    _accounts_only(settings)
    email = body.email.strip().lower()
    throttle: auth.SignInThrottle = request.app.state.login_limiter
    address = request.client.host if request.client else "-"
    device = auth.trusted_device(settings, email, request.cookies.get(auth.DEVICE_COOKIE))
    wait = throttle.wait_s(address, email, device)
    if wait > 0:
        raise auth.too_many(wait, "sign-ins")
    with db.session() as s:
        u = s.scalar(select(User).where(User.email == email))
        stored = u.password_hash if u is not None and not u.disabled else None
    if not auth.verify_password(body.password, stored) or u is None:
        throttle.failed(address, email, device)
        log.info("failed sign-in for %s", email)
        raise AppError(401, "unauthorized", "wrong e-mail or password")
    throttle.succeeded(email, device)
    secret, csrf = auth.create_session(db, settings, u.id)
    _set_cookie(response, settings, auth.SESSION_COOKIE, secret, http_only=True)
    _set_cookie(response, settings, auth.CSRF_COOKIE, csrf, http_only=False)
    if device is None:
        response.set_cookie(auth.DEVICE_COOKIE, auth.device_cookie_value(settings, email),
                            max_age=auth.DEVICE_COOKIE_TTL_S, path=f"{API_AUTH}/login",
                            httponly=True, samesite="strict", secure=settings.COOKIE_SECURE)
    log.info("sign-in of %s", email)
    return LoginResult(user=_user_public(u), csrf_token=csrf, expires_in_s=settings.SESSION_TTL_S)


@router.post("/logout", status_code=204, response_class=Response, responses=err(401, 403))
def logout(p: CurrentUser, db: DbDep, settings: SettingsDep) -> Response:
    """Ends the browser session (cookie auth; needs X-CSRF-Token). With a token: nothing."""
    if p.via == "session" and p.credential_id:
        with db.session() as s:
            s.query(AuthSession).filter(AuthSession.id == p.credential_id).delete()
    response = Response(status_code=204)
    for key in (auth.SESSION_COOKIE, auth.CSRF_COOKIE):
        response.delete_cookie(key, path="/", samesite="lax", secure=settings.COOKIE_SECURE,
                               httponly=key == auth.SESSION_COOKIE)
    return response


@router.get("/me", response_model=Me, responses=err(401))
def me(p: AnyPrincipal, db: DbDep) -> Me:
    user = None
    if p.user_id is not None:
        with db.session() as s:
            u = s.get(User, p.user_id)
            user = _user_public(u) if u is not None else None
    link = {"object_type": p.link[0], "object_id": p.link[1]} if p.link else None
    return Me(mode=p.mode, user=user, via=p.via, read_only=p.read_only, link=link)


@router.post("/users", response_model=UserPublic, status_code=201,
             responses=err(401, 403, 409, 422))
def create_user(body: UserCreate, p: AdminUser, db: DbDep, settings: SettingsDep) -> UserPublic:
    _accounts_only(settings)
    email = auth.normalise_email(body.email)
    auth.validate_password(body.password, email=email)
    try:
        with db.session() as s:
            u = User(email=email, password_hash=auth.hash_password(body.password),
                     is_admin=body.is_admin)
            s.add(u)
            s.flush()
            out = _user_public(u)
    except IntegrityError as exc:
        raise conflict(f"a user {email!r} exists already") from exc
    log.info("user %s created by %s", email, p.email)
    return out


@router.get("/users", response_model=UserList, responses=err(401, 403, 409))
def list_users(p: AdminUser, db: DbDep, settings: SettingsDep) -> UserList:
    _accounts_only(settings)
    with db.session() as s:
        rows = s.scalars(select(User).where(User.email != auth.LOCAL_EMAIL)
                         .order_by(User.created_at, User.id)).all()
        return UserList(items=[_user_public(u) for u in rows])


@router.post("/tokens", response_model=TokenCreated, status_code=201,
             responses=err(401, 403, 409, 422))
def create_token(body: TokenCreate, p: CurrentUser, db: DbDep,
                 settings: SettingsDep) -> TokenCreated:
    _accounts_only(settings)
    assert p.user_id is not None
    secret = auth.new_secret()
    expires = (datetime.now(UTC) + timedelta(days=body.expires_in_days)
               if body.expires_in_days is not None else None)
    with db.session() as s:
        t = ApiToken(user_id=p.user_id, name=body.name, read_only=body.read_only,
                     token_sha256=auth.sha256_hex(secret), expires_at=expires)
        s.add(t)
        s.flush()
        pub = _token_public(t)
    log.info("API token %s (%s, %s) created for %s", pub.id, "read-only" if pub.read_only
             else "read-write", f"expires {expires:%Y-%m-%d}" if expires else "no expiry",
             p.email)
    return TokenCreated(**pub.model_dump(), token=secret)


@router.get("/tokens", response_model=TokenList, responses=err(401))
def list_tokens(p: CurrentUser, db: DbDep) -> TokenList:
    with db.session() as s:
        rows = s.scalars(select(ApiToken).where(ApiToken.user_id == p.user_id)
                         .order_by(ApiToken.created_at, ApiToken.id)).all()
        return TokenList(items=[_token_public(t) for t in rows])


@router.delete("/tokens/{token_id}", status_code=204, response_class=Response,
               responses=err(401, 404))
def revoke_token(token_id: str, p: CurrentUser, db: DbDep) -> Response:
    with db.session() as s:
        t = s.get(ApiToken, token_id)
        if t is None or t.user_id != p.user_id:
            raise not_found("token", token_id)
        if t.revoked_at is None:
            t.revoked_at = datetime.now(UTC)
    log.info("API token %s revoked by %s", token_id, p.email)
    return Response(status_code=204)


def _revoke_tokens(s: Session, user_id: str) -> int:
    q = s.query(ApiToken).filter(ApiToken.user_id == user_id, ApiToken.revoked_at.is_(None))
    return int(q.update({ApiToken.revoked_at: datetime.now(UTC)}, synchronize_session=False))


def _end_sessions(s: Session, user_id: str, keep_id: str | None) -> int:
    q = s.query(AuthSession).filter(AuthSession.user_id == user_id)
    if keep_id is not None:
        q = q.filter(AuthSession.id != keep_id)
    return int(q.delete())


@router.post("/password", response_model=PasswordChanged, responses=err(401, 403, 409, 422, 429))
def change_password(body: PasswordChange, p: CurrentUser, db: DbDep, settings: SettingsDep,
                    request: Request) -> PasswordChanged:
    """Change your own password (the current one is required). Your other browser sessions
    end; API tokens stay valid (revoke them separately)."""
    _accounts_only(settings)
    assert p.user_id is not None  # read-only credentials never get here (POST)
    throttle: auth.Throttle = request.app.state.password_limiter
    key = ("user", p.user_id)
    wait = throttle.wait_s(key)
    if wait > 0:
        raise auth.too_many(wait, "password changes (wrong current password)")
    with db.session() as s:
        u = s.get(User, p.user_id)
        if u is None or not auth.verify_password(body.current_password, u.password_hash):
            throttle.failed(key)
            raise AppError(422, "validation_error", "current_password: wrong password",
                           [{"field": "current_password", "message": "wrong password"}])
        auth.validate_password(body.new_password, field="new_password", email=u.email)
        u.password_hash = auth.hash_password(body.new_password)
        keep = p.credential_id if p.via == "session" else None
        ended = _end_sessions(s, u.id, keep)
    throttle.clear(key)
    log.info("password of %s changed; %d other sessions ended", p.email, ended)
    return PasswordChanged(sessions_ended=ended, tokens_revoked=0)


def _user_or_404(s: Session, user_id: str) -> User:
    u = s.get(User, user_id)
    if u is None or u.email == auth.LOCAL_EMAIL:
        raise not_found("user", user_id)
    return u


@router.post("/users/{user_id}/password-reset", response_model=ResetLink, status_code=201,
             responses=err(401, 403, 404, 409, 422))
def request_password_reset(user_id: str, p: AdminUser, db: DbDep,
                           settings: SettingsDep) -> ResetLink:
    """An administrator asks for a one-time reset link for a user (who forgot their password)
    and gives it to them out of band; the user sets the new password themself
    (``POST /auth/password-reset``), so the administrator never learns it. The link is valid
    for an hour (``RESET_LINK_TTL_S``) and once; a new request invalidates the older link.
    Nothing changes for the user until the link is used."""
    _accounts_only(settings)
    secret = auth.new_secret()
    now = datetime.now(UTC)
    expires = now + timedelta(seconds=auth.RESET_LINK_TTL_S)
    with db.session() as s:
        u = _user_or_404(s, user_id)
        s.query(PasswordReset).filter(PasswordReset.user_id == u.id).delete()
        s.query(PasswordReset).filter(PasswordReset.expires_at <= now).delete()
        s.add(PasswordReset(user_id=u.id, token_sha256=auth.sha256_hex(secret),
                            created_by=p.user_id or "", expires_at=expires))
        email = u.email
    log.info("password-reset link for %s issued by %s (valid until %s)", email, p.email,
             f"{expires:%Y-%m-%d %H:%M:%S}Z")
    return ResetLink(user_id=user_id, token=secret, path=f"#/reset?token={secret}",
                     expires_at=expires)


RESET_INVALID = "this password-reset link is invalid, used or expired: ask an administrator " \
    "for a new one"


@router.post("/password-reset", response_model=PasswordChanged,
             responses=err(400, 409, 422, 429))
@auth.public
def complete_password_reset(body: ResetComplete, db: DbDep, settings: SettingsDep,
                            request: Request) -> PasswordChanged:
    """The user completes a reset with the link's secret and a new password (no sign-in). Then
    all of their browser sessions end, all of their API tokens are revoked and the account's
    sign-in throttle starts again; the link cannot be used twice. A wrong, used or expired
    secret gets the same 400; failures slow down the source address like sign-ins (429)."""
    _accounts_only(settings)
    throttle: auth.Throttle = request.app.state.login_limiter.ip
    key = ("reset", request.client.host if request.client else "-")
    wait = throttle.wait_s(key)
    if wait > 0:
        raise auth.too_many(wait, "password resets")
    now = datetime.now(UTC)
    with db.session() as s:
        r = s.scalar(select(PasswordReset).where(
            PasswordReset.token_sha256 == auth.sha256_hex(body.token)))
        u = s.get(User, r.user_id) if r is not None and r.expires_at > now else None
        if r is None or u is None or u.disabled:
            throttle.failed(key)
            raise AppError(400, "invalid_token", RESET_INVALID)
        # a weak password is refused before the link is spent (the user tries another)
        auth.validate_password(body.new_password, field="new_password", email=u.email)
        u.password_hash = auth.hash_password(body.new_password)
        s.query(PasswordReset).filter(PasswordReset.user_id == u.id).delete()
        ended = _end_sessions(s, u.id, None)
        revoked = _revoke_tokens(s, u.id)
        email, uid = u.email, u.id
    request.app.state.login_limiter.reset_account(email)
    request.app.state.password_limiter.clear(("user", uid))
    throttle.clear(key)
    log.info("password of %s reset through a one-time link; %d sessions ended, %d tokens "
             "revoked", email, ended, revoked)
    return PasswordChanged(sessions_ended=ended, tokens_revoked=revoked)


@router.get("/users/{user_id}/tokens", response_model=TokenList,
            responses=err(401, 403, 404, 409))
def list_user_tokens(user_id: str, p: AdminUser, db: DbDep, settings: SettingsDep) -> TokenList:
    """An administrator lists a user's API tokens: names, dates, read-only, expiry; never the
    secrets (only their sha256 is stored)."""
    _accounts_only(settings)
    with db.session() as s:
        u = _user_or_404(s, user_id)
        rows = s.scalars(select(ApiToken).where(ApiToken.user_id == u.id)
                         .order_by(ApiToken.created_at, ApiToken.id)).all()
        return TokenList(items=[_token_public(t) for t in rows])


@router.delete("/users/{user_id}/tokens", response_model=TokensRevoked,
               responses=err(401, 403, 404, 409))
def revoke_user_tokens(user_id: str, p: AdminUser, db: DbDep,
                       settings: SettingsDep) -> TokensRevoked:
    """An administrator revokes every API token of a user (a lost laptop, a leaving member);
    the user's data stays out of the administrator's reach."""
    _accounts_only(settings)
    with db.session() as s:
        u = _user_or_404(s, user_id)
        n = _revoke_tokens(s, u.id)
        email = u.email
    log.info("%d API tokens of %s revoked by %s", n, email, p.email)
    return TokensRevoked(tokens_revoked=n)
