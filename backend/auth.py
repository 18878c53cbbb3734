"""Who is asking, and what may they see (docs/security.md).

AUTH_MODE=local: every request acts as the one local user (created on start); no checks.
AUTH_MODE=accounts: a request is authenticated by
  1. ``Authorization: Bearer <api token>`` (random, stored as sha256; may be read-only), or
  2. the session cookie of a browser sign-in (HttpOnly, SameSite=Lax; unsafe methods need the
     double-submit header ``X-CSRF-Token`` equal to the ``fr_csrf`` cookie), or
  3. ``X-Share-Token: <link token>``: read-only access to one shared object (and what it
     contains), for anonymous viewers of an unlisted link.
Access to recordings / solutions / comparisons: the owner, members of a team it is shared with
(``read`` or ``write``), the holder of a share link (read). Solutions also follow their
recording; jobs follow their solution (solve) or recording (process). An object one may not read
is reported as 404 (no existence leak); one that may be read but not changed gives 403.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import logging
import math
import re
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from sqlalchemy import ColumnElement, and_, false, or_, select, true
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from zxcvbn import zxcvbn

from backend.config import Settings
from backend.db import Database
from backend.errors import AppError, not_found
from backend.models import (
    ApiToken,
    AuthSession,
    Comparison,
    Job,
    Recording,
    Share,
    ShareLink,
    Solution,
    TeamMember,
    User,
)

log = logging.getLogger(__name__)

LOCAL_EMAIL = "local@localhost"
SESSION_COOKIE = "fr_session"
CSRF_COOKIE = "fr_csrf"
CSRF_HEADER = "X-CSRF-Token"
SHARE_HEADER = "X-Share-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
MIN_PASSWORD_LEN = 10
MIN_SECRET_KEY_LEN = 32
WEAK_SECRETS = frozenset({"change-me", "changeme", "secret", "dev", "development", "test",
                          "password", "please-change-me", "insecure", "default", ""})
TOKEN_LAST_USED_EVERY_S = 60.0
TOKEN_MAX_DAYS = 365  # the longest lifetime an API token may be given (or none: no expiry)
RESET_LINK_TTL_S = 3600.0  # a one-time password-reset link is valid for an hour
INVITATION_TTL_DAYS = 7  # a team invitation not accepted within a week lapses
MIN_ZXCVBN_SCORE = 3  # zxcvbn's score 0-4: 3 = "safely unguessable" (about 10^8 guesses)
ZXCVBN_MAX_CHARS = 100  # zxcvbn's run time grows with the length: the first 100 are scored
# object types of shares and links, and their models
OBJECT_TYPES: dict[str, Any] = {"recording": Recording, "solution": Solution,
                                "comparison": Comparison}


class InsecureConfigError(RuntimeError):
    """The configuration is unsafe for AUTH_MODE=accounts (refused at start)."""


# --- secrets, hashes ---------------------------------------------------------------------------

def new_secret() -> str:
    """A random URL-safe secret (256 bits)."""
    return secrets.token_urlsafe(32)


def sha256_hex(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1


def _b64(b: bytes) -> str:
    return base64.b64encode(b).decode()


def hash_password(password: str, salt: bytes | None = None) -> str:
    """scrypt (RFC 7914) with a per-user 16-byte salt: ``scrypt$n$r$p$salt$hash``."""
    salt = salt or secrets.token_bytes(16)
    dk = hashlib.scrypt(password.encode(), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P,
                        maxmem=64 * 1024 * 1024, dklen=32)
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${_b64(salt)}${_b64(dk)}"


def verify_password(password: str, stored: str | None) -> bool:
    if not stored:
        hash_password(password)  # same cost for unknown users (no timing oracle)
        return False
    try:
        algo, n, r, p, salt_b64, dk_b64 = stored.split("$")
        if algo != "scrypt":
            return False
        salt, want = base64.b64decode(salt_b64), base64.b64decode(dk_b64)
        got = hashlib.scrypt(password.encode(), salt=salt, n=int(n), r=int(r), p=int(p),
                             maxmem=64 * 1024 * 1024, dklen=len(want))
    except (ValueError, TypeError):
        return False
    return hmac.compare_digest(got, want)


def csrf_for(settings: Settings, session_secret: str) -> str:
    """The CSRF token of a session: HMAC(SECRET_KEY, session secret), so it is bound to it."""
    return hmac.new(settings.SECRET_KEY.encode(), b"csrf:" + session_secret.encode(),
                    hashlib.sha256).hexdigest()


def check_secret_key(settings: Settings) -> None:
    """Refuse a default or weak SECRET_KEY outside the local mode."""
    if settings.AUTH_MODE == "local":
        return
    key = settings.SECRET_KEY
    if (key.lower() in WEAK_SECRETS or len(key) < MIN_SECRET_KEY_LEN
            or len(set(key)) < 10):
        raise InsecureConfigError(
            "AUTH_MODE=accounts needs a strong SECRET_KEY (at least "
            f"{MIN_SECRET_KEY_LEN} random characters; the default or a weak value is refused). "
            "Generate one with: python -c \"import secrets; print(secrets.token_urlsafe(48))\"")


# the most common passwords of at least MIN_PASSWORD_LEN characters in public breach corpora
# (and the obvious ones of this service); compared without case, digits and symbols at the ends
COMMON_PASSWORDS = frozenset(("password", "password1", "password12", "password123",
    "password1234", "passw0rd", "qwertyuiop", "qwertyuiop123", "1234567890", "0987654321",
    "1q2w3e4r5t", "1qaz2wsx3edc", "qazwsxedc", "qazwsxedcrfv", "zaq12wsx", "iloveyou",
    "iloveyou123", "princess123", "sunshine123", "football123", "baseball123", "superman123",
    "welcome123", "welcome1234", "letmein123", "trustno1234", "monkey1234", "dragon1234",
    "changeme123", "administrator", "admin12345", "adminadmin", "rootroot12", "abcdefghij",
    "abcdefghijk", "abc1234567", "aaaaaaaaaa", "qwerty1234", "qwerty12345", "asdfghjkl",
    "asdfghjkl123", "zxcvbnm123", "starwars123", "whatever123", "michael123", "jennifer123",
    "computer123", "internet123", "fieldrun123", "fieldrunfieldrun"))
_KEYBOARD_RUNS = ("1234567890", "0987654321", "qwertyuiop", "poiuytrewq", "asdfghjkl",
                  "lkjhgfdsa", "zxcvbnm", "mnbvcxz", "abcdefghijklmnopqrstuvwxyz")
MIN_DISTINCT_CHARS = 5


def _mostly_run(low: str) -> bool:
    """A keyboard row or the alphabet covers all but at most 3 of the characters."""
    shortest = max(3, len(low) - 3)
    for run in _KEYBOARD_RUNS:
        for n in range(len(low), shortest - 1, -1):
            if any(run[k:k + n] in low for k in range(len(run) - n + 1)):
                return True
    return False


def password_weakness(password: str, email: str | None = None) -> str | None:
    """Why ``password`` is too weak, or None. Beyond the length: at least 5 different
    characters, not one of the common passwords, not mostly a keyboard or alphabet run or a
    repetition of a short piece, not the account's e-mail or its name part."""
    if len(password) < MIN_PASSWORD_LEN:
        return f"at least {MIN_PASSWORD_LEN} characters"
    low = password.lower()
    if len(set(low)) < MIN_DISTINCT_CHARS:
        return f"at least {MIN_DISTINCT_CHARS} different characters"
    core = low.strip("0123456789!@#$%^&*()_-+=.,;:?~ ")
    if low in COMMON_PASSWORDS or core in COMMON_PASSWORDS:
        return "one of the most common passwords"
    for n in range(1, len(low) // 2 + 1):
        if len(low) % n == 0 and low[:n] * (len(low) // n) == low:
            return "a repeated piece"
    if _mostly_run(low):
        return "mostly a keyboard or alphabet run"
    if email:
        name = email.lower().split("@", 1)[0]
        if low in (email.lower(), name) or (len(name) >= 4 and name in low
                                             and len(low) - len(name) < 6):
            return "too close to the e-mail address"
    return None


def password_strength(password: str, email: str | None = None) -> str | None:
    """zxcvbn's verdict (a maintained estimator of guesses against dictionaries, names,
    keyboard patterns, dates and l33t substitutions): None when it scores at least
    MIN_ZXCVBN_SCORE, else why, with zxcvbn's warning and suggestion when it has them. The
    e-mail and its name part are passed as user inputs (they count as known words)."""
    inputs = []
    if email:
        low = email.lower()
        inputs = [low, low.split("@", 1)[0], *re.split(r"[^a-z0-9]+", low)]
    r = zxcvbn(password[:ZXCVBN_MAX_CHARS], user_inputs=[x for x in inputs if x])
    if r["score"] >= MIN_ZXCVBN_SCORE:
        return None
    fb = r.get("feedback") or {}
    hints = [str(fb.get("warning") or "").strip(), *(str(x).strip() for x in
                                                    fb.get("suggestions") or [])]
    hint = " ".join(h for h in hints if h)
    why = (f"too easy to guess (strength {r['score']} of 4, at least {MIN_ZXCVBN_SCORE} "
           "needed)")
    return f"{why}: {hint}" if hint else why


def validate_password(password: str, field: str = "password",
                      email: str | None = None) -> None:
    """The built-in rule (password_weakness), then zxcvbn (password_strength); 422."""
    why = password_weakness(password, email) or password_strength(password, email)
    if why:
        raise AppError(422, "validation_error", f"{field}: {why}",
                       [{"field": field, "message": why}])


# --- users at start ----------------------------------------------------------------------------

def _get_or_create_user(db: Database, email: str, password_hash: str | None,
                        is_admin: bool) -> tuple[str, bool]:
    with db.session() as s:
        uid = s.scalar(select(User.id).where(User.email == email))
    if uid is not None:
        return uid, False
    try:
        with db.session() as s:
            u = User(email=email, password_hash=password_hash, is_admin=is_admin)
            s.add(u)
            s.flush()
            return u.id, True
    except IntegrityError:  # created concurrently by another process
        with db.session() as s:
            uid = s.scalar(select(User.id).where(User.email == email))
        assert uid is not None
        return uid, False


def ensure_local_user(db: Database) -> str:
    """The user every request acts as in AUTH_MODE=local (it cannot sign in)."""
    uid, _ = _get_or_create_user(db, LOCAL_EMAIL, None, is_admin=True)
    return uid


def bootstrap_admin(db: Database, settings: Settings) -> str | None:
    """First run of AUTH_MODE=accounts: ADMIN_EMAIL/ADMIN_PASSWORD become an admin when no admin
    with a password exists yet. Returns the new admin's id or None."""
    with db.session() as s:
        have_admin = s.scalar(select(User.id).where(User.is_admin.is_(True),
                                                    User.password_hash.is_not(None)).limit(1))
    if have_admin is not None:
        return None
    if not settings.ADMIN_EMAIL or not settings.ADMIN_PASSWORD:
        log.warning("AUTH_MODE=accounts and no admin account yet: set ADMIN_EMAIL and "
                    "ADMIN_PASSWORD for the first start to create one")
        return None
    why = (password_weakness(settings.ADMIN_PASSWORD, settings.ADMIN_EMAIL)
           or password_strength(settings.ADMIN_PASSWORD, settings.ADMIN_EMAIL))
    if why:
        raise InsecureConfigError(f"ADMIN_PASSWORD: {why}")
    email = normalise_email(settings.ADMIN_EMAIL)
    uid, created = _get_or_create_user(db, email, hash_password(settings.ADMIN_PASSWORD),
                                       is_admin=True)
    if created:
        log.info("bootstrap admin account created for %s (from ADMIN_EMAIL)", email)
    return uid if created else None


def normalise_email(email: str) -> str:
    e = email.strip().lower()
    if not re.fullmatch(r"[^@\s]+@[^@\s]+", e) or len(e) > 254:
        raise AppError(422, "validation_error", "email: not an e-mail address",
                       [{"field": "email", "message": "not an e-mail address"}])
    return e


# --- the principal of a request ----------------------------------------------------------------

@dataclass(frozen=True)
class Principal:
    mode: str  # "local" | "accounts"
    user_id: str | None = None
    email: str | None = None
    is_admin: bool = False
    via: str = "anonymous"  # local | session | token | link | anonymous
    read_only: bool = False
    link: tuple[str, str] | None = None  # (object type, id) granted by X-Share-Token
    credential_id: str | None = None  # id of the session / token / link used

    @property
    def all_access(self) -> bool:
        return self.mode == "local"


def _unauthorized(msg: str = "authentication required: sign in or send "
                  "'Authorization: Bearer <token>'") -> AppError:
    return AppError(401, "unauthorized", msg)


def _forbidden(msg: str) -> AppError:
    return AppError(403, "forbidden", msg)


def _user_principal(s: Session, user_id: str, via: str, read_only: bool,
                    credential_id: str) -> Principal | None:
    u = s.get(User, user_id)
    if u is None or u.disabled:
        return None
    return Principal(mode="accounts", user_id=u.id, email=u.email, is_admin=u.is_admin,
                     via=via, read_only=read_only, credential_id=credential_id)


def resolve(request: Request, db: Database, settings: Settings,
            check_csrf: bool = True) -> Principal:
    """The principal of a request (no policy besides credentials being valid and, for cookie
    sessions on unsafe methods, the CSRF header when ``check_csrf``)."""
    if settings.AUTH_MODE == "local":
        return Principal(mode="local", user_id=request.app.state.local_user_id,
                         email=LOCAL_EMAIL, is_admin=True, via="local")
    now = datetime.now(UTC)
    authz = request.headers.get("authorization")
    if authz:
        scheme, _, secret = authz.partition(" ")
        if scheme.lower() != "bearer" or not secret.strip():
            raise _unauthorized("Authorization: expected 'Bearer <token>'")
        with db.session() as s:
            tok = s.scalar(select(ApiToken).where(
                ApiToken.token_sha256 == sha256_hex(secret.strip())))
            if tok is None or tok.revoked_at is not None:
                raise _unauthorized("invalid or revoked API token")
            if tok.expires_at is not None and tok.expires_at <= now:
                raise _unauthorized(f"API token expired at {tok.expires_at.isoformat()}: "
                                    "create a new one")
            p = _user_principal(s, tok.user_id, "token", tok.read_only, tok.id)
            if p is None:
                raise _unauthorized("invalid or revoked API token")
            last = tok.last_used_at
            if last is None or (now - last).total_seconds() > TOKEN_LAST_USED_EVERY_S:
                tok.last_used_at = now
        return p
    cookie = request.cookies.get(SESSION_COOKIE)
    if cookie:
        with db.session() as s:
            sess = s.scalar(select(AuthSession).where(
                AuthSession.token_sha256 == sha256_hex(cookie)))
            p = None
            if sess is not None and sess.expires_at > now:
                p = _user_principal(s, sess.user_id, "session", False, sess.id)
        if p is not None:
            if check_csrf and request.method not in SAFE_METHODS:
                header = request.headers.get(CSRF_HEADER, "")
                want = csrf_for(settings, cookie)
                if not (header and hmac.compare_digest(header, want)
                        and hmac.compare_digest(request.cookies.get(CSRF_COOKIE, ""), want)):
                    raise _forbidden(f"CSRF check failed: send the {CSRF_HEADER} header with "
                                     f"the value of the {CSRF_COOKIE} cookie")
            return p
        # an expired / unknown session cookie: treated as anonymous (the login page works)
    link = request.headers.get(SHARE_HEADER)
    if link:
        found = find_link(db, link)
        if found is None:
            raise AppError(404, "not_found", "share link not found or revoked")
        return Principal(mode="accounts", via="link", read_only=True,
                         link=(found.object_type, found.object_id), credential_id=found.id)
    return Principal(mode="accounts")


def find_link(db: Database, secret: str) -> ShareLink | None:
    with db.session() as s:
        ln = s.scalar(select(ShareLink).where(ShareLink.token_sha256 == sha256_hex(secret)))
    if ln is None or ln.revoked_at is not None:
        return None
    return ln


def authenticate(request: Request) -> Principal:
    """Router-wide dependency: resolve the principal, enforce CSRF and read-only credentials,
    refuse anonymous requests to every route not marked with ``public``."""
    cached = getattr(request.state, "principal", None)
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    endpoint = getattr(request.scope.get("route"), "endpoint", None)
    is_public = getattr(endpoint, PUBLIC_ATTR, False)
    reads_only = getattr(endpoint, READS_ONLY_ATTR, False)
    settings: Settings = request.app.state.settings
    if is_public and settings.AUTH_MODE != "local":
        # public routes (health, info, defaults, sign-in, link viewer) use no principal: any
        # credential sent along (a revoked token, an expired link, garbage) is ignored, and
        # they do not depend on the database to look it up
        p = Principal(mode="accounts")
        request.state.principal = p
        return p
    p = resolve(request, request.app.state.db, settings, check_csrf=not is_public)
    if p.read_only and request.method not in SAFE_METHODS and not (is_public or reads_only):
        raise _forbidden("this credential is read-only")
    if p.user_id is None and p.link is None and not is_public:
        raise _unauthorized()
    request.state.principal = p
    return p


PUBLIC_ATTR = "__auth_public__"
READS_ONLY_ATTR = "__auth_reads_only__"
F = TypeVar("F", bound=Callable[..., Any])


def reads_only(fn: F) -> F:
    """Marks a POST route that changes nothing (a query too large for a URL): read-only
    credentials (read-only tokens, share links) may call it; cookie sessions still send the
    CSRF header, as on every unsafe method."""
    setattr(fn, READS_ONLY_ATTR, True)
    return fn


def public(fn: F) -> F:
    """Marks a route function that anonymous requests may call (health, info, sign-in, link
    viewer). Every other route needs a user (or a share link, where the route allows it)."""
    setattr(fn, PUBLIC_ATTR, True)
    return fn


def _viewer(p: Annotated[Principal, Depends(authenticate)]) -> Principal:
    if p.user_id is None and p.link is None:
        raise _unauthorized()
    return p


def _user(p: Annotated[Principal, Depends(authenticate)]) -> Principal:
    if p.user_id is None:
        raise _unauthorized()
    return p


def _admin(p: Annotated[Principal, Depends(_user)]) -> Principal:
    if not p.is_admin:
        raise _forbidden("admin only")
    return p


Viewer = Annotated[Principal, Depends(_viewer)]  # a user or a share-link holder
CurrentUser = Annotated[Principal, Depends(_user)]  # a signed-in user / token / local user
AdminUser = Annotated[Principal, Depends(_admin)]
AnyPrincipal = Annotated[Principal, Depends(authenticate)]


# --- access rules as SQL -----------------------------------------------------------------------

def _team_ids(uid: str) -> Any:
    return select(TeamMember.team_id).where(TeamMember.user_id == uid)


def _shared_ids(otype: str, uid: str, write: bool) -> Any:
    q = select(Share.object_id).where(Share.object_type == otype,
                                      Share.team_id.in_(_team_ids(uid)))
    if write:
        q = q.where(Share.permission == "write")
    return q


def _own_clause(p: Principal, model: Any, otype: str, write: bool) -> ColumnElement[bool]:
    if p.all_access:
        return true()
    conds: list[ColumnElement[bool]] = []
    if p.user_id is not None:
        conds += [model.owner_id == p.user_id,
                  model.id.in_(_shared_ids(otype, p.user_id, write))]
    if p.link is not None and p.link[0] == otype and not write:
        conds.append(model.id == p.link[1])
    return or_(*conds) if conds else false()


def recording_clause(p: Principal, write: bool = False) -> ColumnElement[bool]:
    return _own_clause(p, Recording, "recording", write)


def solution_clause(p: Principal, write: bool = False) -> ColumnElement[bool]:
    if p.all_access:
        return true()
    recs = select(Recording.id).where(recording_clause(p, write))
    return or_(_own_clause(p, Solution, "solution", write), Solution.recording_id.in_(recs))


def comparison_clause(p: Principal, write: bool = False) -> ColumnElement[bool]:
    return _own_clause(p, Comparison, "comparison", write)


def job_clause(p: Principal, write: bool = False) -> ColumnElement[bool]:
    if p.all_access:
        return true()
    recs = select(Recording.id).where(recording_clause(p, write))
    sols = select(Solution.id).where(solution_clause(p, write))
    return or_(and_(Job.solution_id.is_(None), Job.recording_id.in_(recs)),
               Job.solution_id.in_(sols))


CLAUSES: dict[str, tuple[Any, Callable[..., ColumnElement[bool]]]] = {
    "recording": (Recording, recording_clause), "solution": (Solution, solution_clause),
    "comparison": (Comparison, comparison_clause), "job": (Job, job_clause)}


def require(db: Database, p: Principal, otype: str, obj_id: str,
            need: str = "read") -> None:
    """404 unless ``p`` may read the object; 403 when it may read but ``need`` is
    ``write`` (owner or team write share) or ``owner`` and that is not granted."""
    model, clause = CLAUSES[otype]
    with db.session() as s:
        if s.scalar(select(model.id).where(model.id == obj_id, clause(p))) is None:
            raise not_found(otype, obj_id)
        if need == "read" or p.all_access:
            return
        if need == "write":
            ok = s.scalar(select(model.id).where(model.id == obj_id, clause(p, write=True)))
        else:  # owner
            ok = s.scalar(select(model.id).where(model.id == obj_id,
                                                 model.owner_id == p.user_id))
    if ok is None:
        raise _forbidden(f"{otype} {obj_id!r}: no {need} permission")


def readable_solution_ids(db: Database, owner_id: str | None, mode: str,
                          ids: list[str]) -> set[str]:
    """Of ``ids``, the solutions the user ``owner_id`` may read now."""
    p = Principal(mode=mode, user_id=owner_id)
    with db.session() as s:
        return set(s.scalars(select(Solution.id).where(Solution.id.in_(ids),
                                                       solution_clause(p))))


def create_session(db: Database, settings: Settings, user_id: str) -> tuple[str, str]:
    """A new browser session: (session secret for the cookie, its CSRF token)."""
    secret = new_secret()
    now = datetime.now(UTC)
    with db.session() as s:
        s.query(AuthSession).filter(AuthSession.expires_at <= now).delete()
        s.add(AuthSession(user_id=user_id, token_sha256=sha256_hex(secret),
                          expires_at=now + timedelta(seconds=settings.SESSION_TTL_S)))
    return secret, csrf_for(settings, secret)


# --- failed password checks: back-off per source address and per account ---------------------

@dataclass(frozen=True)
class Backoff:
    free: int  # failures within the window that cost nothing
    base_s: float  # the first wait
    cap_s: float  # the longest wait
    window_s: float  # failures older than this are forgotten


class Throttle:
    """Exponential back-off after failed password checks, in memory (per process).

    Each key (``("ip", address)``, ``("acct", e-mail)``, ``("device", id)``, ...) keeps its
    failures of the last ``window_s`` seconds. The first ``free`` of them cost nothing; after
    that the key must wait ``min(cap_s, base_s * 2**(n - free))`` seconds after its last
    failure before the next check. Nothing is ever locked for longer than ``cap_s``, and a key
    forgets its failures ``window_s`` after the last one, so no key can be locked out for good.
    """

    def __init__(self, rule: Backoff, clock: Callable[[], float] = time.monotonic,
                 max_keys: int = 100_000) -> None:
        self.rule = rule
        self.free, self.base_s, self.cap_s, self.window_s = (rule.free, rule.base_s,
                                                             rule.cap_s, rule.window_s)
        self.clock = clock
        self.max_keys = max_keys
        self._fail: dict[tuple[str, ...], list[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, key: tuple[str, ...], now: float) -> list[float]:
        xs = [t for t in self._fail.get(key, ()) if now - t < self.window_s]
        if xs:
            self._fail[key] = xs
        else:
            self._fail.pop(key, None)
        return xs

    def delay_for(self, n_failures: int) -> float:
        """The wait after the last of ``n_failures`` recent failures."""
        if n_failures < self.free or n_failures == 0:
            return 0.0
        return float(min(self.cap_s, self.base_s * 2.0 ** (n_failures - self.free)))

    def wait_s(self, key: tuple[str, ...]) -> float:
        """Seconds until ``key`` may try again (0: now)."""
        now = self.clock()
        with self._lock:
            xs = self._recent(key, now)
            if not xs:
                return 0.0
            return max(0.0, xs[-1] + self.delay_for(len(xs)) - now)

    def failures(self, key: tuple[str, ...]) -> int:
        with self._lock:
            return len(self._recent(key, self.clock()))

    def failed(self, key: tuple[str, ...]) -> None:
        now = self.clock()
        with self._lock:
            if len(self._fail) >= self.max_keys:  # bounded memory: forget expired keys first
                for k in list(self._fail):
                    self._recent(k, now)
                while len(self._fail) >= self.max_keys:
                    self._fail.pop(next(iter(self._fail)))
            self._fail.setdefault(key, []).append(now)

    def clear(self, key: tuple[str, ...]) -> None:
        with self._lock:
            self._fail.pop(key, None)

    def clear_matching(self, pred: Callable[[tuple[str, ...]], bool]) -> None:
        with self._lock:
            for k in [k for k in self._fail if pred(k)]:
                del self._fail[k]


# sign-in: per source address (spraying many accounts from one address) and per account from
# clients it has not seen sign in before (guessing one account from many addresses). A browser
# or script that signed in to an account before holds a device cookie for it and is throttled
# on its own key only, so others' failures never block the account's owner (OWASP "device
# cookies"); password changes have a throttle of their own per user.
SIGNIN_IP = Backoff(free=20, base_s=1.0, cap_s=300.0, window_s=900.0)
SIGNIN_ACCOUNT = Backoff(free=5, base_s=1.0, cap_s=60.0, window_s=900.0)
SIGNIN_DEVICE = Backoff(free=5, base_s=1.0, cap_s=60.0, window_s=900.0)
PASSWORD_CHANGE = Backoff(free=5, base_s=1.0, cap_s=60.0, window_s=900.0)
DEVICE_COOKIE = "fr_device"
DEVICE_COOKIE_TTL_S = 365 * 24 * 3600


class SignInThrottle:
    """The sign-in throttles: ``ip``, ``acct`` (untrusted clients) and ``device`` keys."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.ip = Throttle(SIGNIN_IP, clock)
        self.account = Throttle(SIGNIN_ACCOUNT, clock)
        self.device = Throttle(SIGNIN_DEVICE, clock)

    def wait_s(self, address: str, email: str, device: str | None) -> float:
        if device is not None:
            return self.device.wait_s(("device", email, device))
        return max(self.ip.wait_s(("ip", address)), self.account.wait_s(("acct", email)))

    def failed(self, address: str, email: str, device: str | None) -> None:
        if device is not None:
            self.device.failed(("device", email, device))
        else:
            self.ip.failed(("ip", address))
            self.account.failed(("acct", email))

    def succeeded(self, email: str, device: str | None) -> None:
        # the source address keeps its count: signing in to one's own account between guesses
        # at others must not reset it
        self.account.clear(("acct", email))
        if device is not None:
            self.device.clear(("device", email, device))

    def reset_account(self, email: str) -> None:
        """A completed password reset: the account's counters start again."""
        self.account.clear(("acct", email))
        self.device.clear_matching(lambda k: len(k) > 1 and k[1] == email)


def device_cookie_value(settings: Settings, email: str) -> str:
    """A device cookie for ``email``: ``<id>.<HMAC(SECRET_KEY, email, id)>``."""
    dev = secrets.token_urlsafe(16)
    return f"{dev}.{_device_mac(settings, email, dev)}"


def _device_mac(settings: Settings, email: str, dev: str) -> str:
    return hmac.new(settings.SECRET_KEY.encode(), f"device:{email}:{dev}".encode(),
                    hashlib.sha256).hexdigest()[:32]


def trusted_device(settings: Settings, email: str, cookie: str | None) -> str | None:
    """The device id of a valid device cookie for ``email``, else None (untrusted client)."""
    if not cookie or "." not in cookie or len(cookie) > 200:
        return None
    dev, _, mac = cookie.partition(".")
    if not dev or not hmac.compare_digest(mac, _device_mac(settings, email, dev)):
        return None
    return dev


def too_many(wait_s: float, what: str) -> AppError:
    """429 with the wait in the message and a Retry-After header."""
    secs = max(1, math.ceil(wait_s))
    exc = AppError(429, "too_many_requests",
                   f"too many failed {what}; try again in {secs} s",
                   headers={"Retry-After": str(secs)})
    return exc


# --- no secrets in logs ------------------------------------------------------------------------

_REDACT = [
    (re.compile(r"(?i)(bearer\s+)[A-Za-z0-9._~+/=-]+"), r"\1[redacted]"),
    (re.compile(r"(/shared/)[A-Za-z0-9_-]+"), r"\1[redacted]"),
    (re.compile(r"(?i)((?:password|token|secret|session|csrf)[\"']?\s*[:=]\s*[\"']?)"
                r"[^\s\"'&,;]+"), r"\1[redacted]"),
]


def redact(text: str) -> str:
    for pat, rep in _REDACT:
        text = pat.sub(rep, text)
    return text


class RedactFilter(logging.Filter):
    """Rewrites a record's message so that tokens, share links and passwords do not reach a
    log (installed on the root logger's handlers and on uvicorn's loggers)."""

    def filter(self, record: logging.LogRecord) -> bool:
        # the arguments one by one, so formatters that read record.args themselves (uvicorn's
        # access log unpacks (client, method, path, version, status)) keep working
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(v) if isinstance(v, str) else v
                           for k, v in record.args.items()}
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        try:
            msg = record.getMessage()
        except Exception:
            return True
        clean = redact(msg)
        if clean != msg and record.name != "uvicorn.access":  # a secret inside a non-str arg
            record.msg, record.args = clean, ()
        return True


def install_log_redaction() -> None:
    f = RedactFilter()
    for name in ("", "uvicorn", "uvicorn.access", "uvicorn.error", "backend"):
        lg = logging.getLogger(name)
        if not any(isinstance(x, RedactFilter) for x in lg.filters):
            lg.addFilter(f)
        for h in lg.handlers:
            if not any(isinstance(x, RedactFilter) for x in h.filters):
                h.addFilter(f)
