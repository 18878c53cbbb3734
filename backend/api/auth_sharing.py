"""Teams, shares with teams (read / write), unlisted read-only links, the link viewer."""

from __future__ import annotations

import logging
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from typing import Any, Literal

from fastapi import APIRouter, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from backend import auth
from backend.api.deps import DbDep, SettingsDep, err
from backend.auth import CurrentUser, Principal
from backend.db import Database
from backend.errors import AppError, not_found
from backend.models import Comparison, Share, ShareLink, Team, TeamInvitation, TeamMember, User
from backend.schemas import ComparisonPublic, RecordingPublic, SolutionPublic
from backend.store import comparisons as comparisons_store
from backend.store import recordings as recordings_store
from backend.store import solutions as solutions_store

log = logging.getLogger(__name__)
router = APIRouter(tags=["sharing"])


class TeamCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=200)


class TeamMemberPublic(BaseModel):
    user_id: str
    email: str


class TeamPublic(BaseModel):
    id: str
    name: str
    owner_id: str
    created_at: datetime
    members: list[TeamMemberPublic]


class TeamList(BaseModel):
    items: list[TeamPublic]


class InvitationCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    email: str = Field(max_length=254)


class InvitationPublic(BaseModel):
    """A pending invitation as its team's owner sees it."""
    id: str
    team_id: str
    email: str
    created_at: datetime
    expires_at: datetime


class InvitationList(BaseModel):
    items: list[InvitationPublic]


class MyInvitation(BaseModel):
    """A pending invitation as the invitee sees it."""
    id: str
    team_id: str
    team_name: str
    invited_by: str = Field(description="e-mail of the team's owner")
    created_at: datetime
    expires_at: datetime


class MyInvitationList(BaseModel):
    items: list[MyInvitation]


class ShareCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    team_id: str
    permission: Literal["read", "write"] = "read"


class SharePublic(BaseModel):
    id: str
    object_type: str
    object_id: str
    team_id: str
    permission: str
    created_at: datetime


class LinkPublic(BaseModel):
    id: str
    object_type: str
    object_id: str
    created_at: datetime
    revoked_at: datetime | None


class LinkCreated(LinkPublic):
    token: str = Field(description="the secret of the link: shown once; viewers open "
                       "/#/shared/<token> and the frontend sends it as X-Share-Token")


class ShareList(BaseModel):
    teams: list[SharePublic]
    links: list[LinkPublic]


class SharedObject(BaseModel):
    object_type: str
    recording: RecordingPublic | None = None
    solution: SolutionPublic | None = None
    comparison: ComparisonPublic | None = None


# --- teams -------------------------------------------------------------------------------------

def _team_public(db: Database, team_id: str) -> TeamPublic:
    with db.session() as s:
        t = s.get(Team, team_id)
        if t is None:
            raise not_found("team", team_id)
        rows = s.execute(select(User.id, User.email).join(TeamMember, TeamMember.user_id == User.id)
                         .where(TeamMember.team_id == team_id).order_by(User.email)).all()
        return TeamPublic(id=t.id, name=t.name, owner_id=t.owner_id, created_at=t.created_at,
                          members=[TeamMemberPublic(user_id=i, email=e) for i, e in rows])


def _member_team(db: Database, p: Principal, team_id: str, owner: bool = False) -> Team:
    """The team when ``p`` is a member (404 otherwise); 403 when ``owner`` and not the owner."""
    with db.session() as s:
        t = s.get(Team, team_id)
        member = t is not None and s.get(TeamMember, (team_id, p.user_id)) is not None
    if t is None or not member:
        raise not_found("team", team_id)
    if owner and t.owner_id != p.user_id:
        raise AppError(403, "forbidden", f"team {team_id!r}: only its owner may change it")
    return t


@router.post("/teams", response_model=TeamPublic, status_code=201, responses=err(401, 422))
def create_team(body: TeamCreate, p: CurrentUser, db: DbDep) -> TeamPublic:
    assert p.user_id is not None
    with db.session() as s:
        t = Team(name=body.name, owner_id=p.user_id)
        s.add(t)
        s.flush()
        s.add(TeamMember(team_id=t.id, user_id=p.user_id))
        tid = t.id
    return _team_public(db, tid)


@router.get("/teams", response_model=TeamList, responses=err(401))
def list_teams(p: CurrentUser, db: DbDep) -> TeamList:
    with db.session() as s:
        ids = list(s.scalars(select(TeamMember.team_id).where(TeamMember.user_id == p.user_id)))
    return TeamList(items=sorted((_team_public(db, i) for i in ids), key=lambda t: t.name))


@router.get("/teams/{team_id}", response_model=TeamPublic, responses=err(401, 404))
def get_team(team_id: str, p: CurrentUser, db: DbDep) -> TeamPublic:
    _member_team(db, p, team_id)
    return _team_public(db, team_id)


@router.delete("/teams/{team_id}", status_code=204, response_class=Response,
               responses=err(401, 403, 404))
def delete_team(team_id: str, p: CurrentUser, db: DbDep) -> Response:
    _member_team(db, p, team_id, owner=True)
    with db.session() as s:
        s.query(Share).filter(Share.team_id == team_id).delete()
        s.query(TeamInvitation).filter(TeamInvitation.team_id == team_id).delete()
        s.query(TeamMember).filter(TeamMember.team_id == team_id).delete()
        s.query(Team).filter(Team.id == team_id).delete()
    return Response(status_code=204)


def _invitation_public(x: TeamInvitation) -> InvitationPublic:
    return InvitationPublic(id=x.id, team_id=x.team_id, email=x.email, created_at=x.created_at,
                            expires_at=x.expires_at)


@router.post("/teams/{team_id}/invitations", response_model=InvitationPublic, status_code=202,
             responses=err(401, 403, 404, 422))
def invite(team_id: str, body: InvitationCreate, p: CurrentUser, db: DbDep) -> InvitationPublic:
    """The team's owner invites an e-mail address; the invitee becomes a member when they
    accept (``POST /invitations/{id}/accept``). The answer is the same whether or not a user
    with that address exists (no user enumeration): the invitation is stored by address, no
    user is looked up. It lapses after INVITATION_TTL_DAYS (7) days; inviting the same
    address again renews it."""
    _member_team(db, p, team_id, owner=True)
    email = auth.normalise_email(body.email)
    now = datetime.now(UTC)
    expires = now + timedelta(days=auth.INVITATION_TTL_DAYS)
    with db.session() as s:
        s.query(TeamInvitation).filter(TeamInvitation.expires_at <= now).delete()
        x = s.scalar(select(TeamInvitation).where(TeamInvitation.team_id == team_id,
                                                  TeamInvitation.email == email))
        if x is None:
            x = TeamInvitation(team_id=team_id, email=email, invited_by=p.user_id or "")
            s.add(x)
        x.created_at, x.expires_at = now, expires
        s.flush()
        out = _invitation_public(x)
    log.info("invitation %s to team %s sent by %s", out.id, team_id, p.email)
    return out


@router.get("/teams/{team_id}/invitations", response_model=InvitationList,
            responses=err(401, 403, 404))
def list_team_invitations(team_id: str, p: CurrentUser, db: DbDep) -> InvitationList:
    """The team owner's pending (not yet accepted, declined or lapsed) invitations."""
    _member_team(db, p, team_id, owner=True)
    now = datetime.now(UTC)
    with db.session() as s:
        rows = s.scalars(select(TeamInvitation).where(TeamInvitation.team_id == team_id,
                                                      TeamInvitation.expires_at > now)
                         .order_by(TeamInvitation.created_at, TeamInvitation.id)).all()
        return InvitationList(items=[_invitation_public(x) for x in rows])


@router.delete("/teams/{team_id}/invitations/{invitation_id}", status_code=204,
               response_class=Response, responses=err(401, 403, 404))
def cancel_invitation(team_id: str, invitation_id: str, p: CurrentUser, db: DbDep) -> Response:
    """The team owner withdraws a pending invitation."""
    _member_team(db, p, team_id, owner=True)
    with db.session() as s:
        x = s.get(TeamInvitation, invitation_id)
        if x is None or x.team_id != team_id:
            raise not_found("invitation", invitation_id)
        s.delete(x)
    return Response(status_code=204)


@router.get("/invitations", response_model=MyInvitationList, responses=err(401))
def my_invitations(p: CurrentUser, db: DbDep) -> MyInvitationList:
    """The caller's pending invitations (to their account's e-mail address)."""
    now = datetime.now(UTC)
    with db.session() as s:
        rows = s.execute(
            select(TeamInvitation, Team.name, User.email)
            .join(Team, Team.id == TeamInvitation.team_id)
            .join(User, User.id == Team.owner_id)
            .where(TeamInvitation.email == (p.email or ""), TeamInvitation.expires_at > now)
            .order_by(TeamInvitation.created_at, TeamInvitation.id)).all()
        return MyInvitationList(items=[
            MyInvitation(id=x.id, team_id=x.team_id, team_name=name, invited_by=owner,
                         created_at=x.created_at, expires_at=x.expires_at)
            for x, name, owner in rows])


def _my_invitation(db: Database, p: Principal, invitation_id: str) -> TeamInvitation:
    """The caller's pending invitation; 404 for anyone else's, a lapsed or an unknown one."""
    with db.session() as s:
        x = s.get(TeamInvitation, invitation_id)
    if x is None or x.email != p.email or x.expires_at <= datetime.now(UTC):
        raise not_found("invitation", invitation_id)
    return x


@router.post("/invitations/{invitation_id}/accept", response_model=TeamPublic,
             responses=err(401, 403, 404))
def accept_invitation(invitation_id: str, p: CurrentUser, db: DbDep) -> TeamPublic:
    """The invitee accepts: they become a member of the team (and see what it shares)."""
    x = _my_invitation(db, p, invitation_id)
    try:
        with db.session() as s:
            if s.get(TeamMember, (x.team_id, p.user_id)) is None:
                s.add(TeamMember(team_id=x.team_id, user_id=p.user_id))
            s.query(TeamInvitation).filter(TeamInvitation.id == x.id).delete()
    except IntegrityError:  # accepted twice at once, or the team deleted meanwhile
        _member_team(db, p, x.team_id)
    log.info("%s accepted the invitation to team %s", p.email, x.team_id)
    return _team_public(db, x.team_id)


@router.post("/invitations/{invitation_id}/decline", status_code=204, response_class=Response,
             responses=err(401, 403, 404))
def decline_invitation(invitation_id: str, p: CurrentUser, db: DbDep) -> Response:
    """The invitee declines: the invitation is gone, nothing else changes."""
    x = _my_invitation(db, p, invitation_id)
    with db.session() as s:
        s.query(TeamInvitation).filter(TeamInvitation.id == x.id).delete()
    return Response(status_code=204)


@router.delete("/teams/{team_id}/members/{user_id}", status_code=204, response_class=Response,
               responses=err(401, 403, 404, 409))
def remove_member(team_id: str, user_id: str, p: CurrentUser, db: DbDep) -> Response:
    """The team owner removes a member; a member removes themself (leaves)."""
    t = _member_team(db, p, team_id, owner=user_id != p.user_id)
    if user_id == t.owner_id:
        raise AppError(409, "conflict", "the owner cannot leave the team; delete it instead")
    with db.session() as s:
        m = s.get(TeamMember, (team_id, user_id))
        if m is None:
            raise not_found("team member", user_id)
        s.delete(m)
    return Response(status_code=204)


# --- shares and links of recordings / solutions / comparisons ---------------------------------

def _share_public(x: Share) -> SharePublic:
    return SharePublic(id=x.id, object_type=x.object_type, object_id=x.object_id,
                       team_id=x.team_id, permission=x.permission, created_at=x.created_at)


def _link_public(x: ShareLink) -> LinkPublic:
    return LinkPublic(id=x.id, object_type=x.object_type, object_id=x.object_id,
                      created_at=x.created_at, revoked_at=x.revoked_at)


def _share_routes(otype: str, plural: str) -> None:
    base = f"/{plural}/{{obj_id}}"

    def list_shares(obj_id: str, p: CurrentUser, db: DbDep) -> ShareList:
        auth.require(db, p, otype, obj_id, "owner")
        with db.session() as s:
            shares = s.scalars(select(Share).where(Share.object_type == otype,
                                                   Share.object_id == obj_id)
                               .order_by(Share.created_at, Share.id)).all()
            links = s.scalars(select(ShareLink).where(ShareLink.object_type == otype,
                                                      ShareLink.object_id == obj_id)
                              .order_by(ShareLink.created_at, ShareLink.id)).all()
            return ShareList(teams=[_share_public(x) for x in shares],
                             links=[_link_public(x) for x in links])

    def share(obj_id: str, body: ShareCreate, p: CurrentUser, db: DbDep) -> SharePublic:
        auth.require(db, p, otype, obj_id, "owner")
        _member_team(db, p, body.team_id)  # one shares only with one's own teams
        with db.session() as s:
            x = s.scalar(select(Share).where(Share.object_type == otype,
                                             Share.object_id == obj_id,
                                             Share.team_id == body.team_id))
            if x is None:
                x = Share(object_type=otype, object_id=obj_id, team_id=body.team_id,
                          permission=body.permission, created_by=p.user_id)
                s.add(x)
            x.permission = body.permission
            s.flush()
            return _share_public(x)

    def unshare(obj_id: str, share_id: str, p: CurrentUser, db: DbDep) -> Response:
        auth.require(db, p, otype, obj_id, "owner")
        with db.session() as s:
            x = s.get(Share, share_id)
            if x is None or x.object_type != otype or x.object_id != obj_id:
                raise not_found("share", share_id)
            s.delete(x)
        return Response(status_code=204)

    def create_link(obj_id: str, p: CurrentUser, db: DbDep) -> LinkCreated:
        auth.require(db, p, otype, obj_id, "owner")
        secret = auth.new_secret()
        with db.session() as s:
            x = ShareLink(object_type=otype, object_id=obj_id,
                          token_sha256=auth.sha256_hex(secret), created_by=p.user_id or "")
            s.add(x)
            s.flush()
            pub = _link_public(x)
        log.info("share link %s created for %s %s", pub.id, otype, obj_id)
        return LinkCreated(**pub.model_dump(), token=secret)

    def revoke_link(obj_id: str, link_id: str, p: CurrentUser, db: DbDep) -> Response:
        auth.require(db, p, otype, obj_id, "owner")
        with db.session() as s:
            x = s.get(ShareLink, link_id)
            if x is None or x.object_type != otype or x.object_id != obj_id:
                raise not_found("link", link_id)
            if x.revoked_at is None:
                x.revoked_at = datetime.now(UTC)
        return Response(status_code=204)

    routes: list[tuple[str, str, Callable[..., Any], dict[str, Any]]] = [
        ("GET", f"{base}/shares", list_shares,
         {"response_model": ShareList, "responses": err(401, 403, 404)}),
        ("POST", f"{base}/shares", share,
         {"response_model": SharePublic, "status_code": 201,
          "responses": err(401, 403, 404, 422)}),
        ("DELETE", f"{base}/shares/{{share_id}}", unshare,
         {"status_code": 204, "response_class": Response, "responses": err(401, 403, 404)}),
        ("POST", f"{base}/links", create_link,
         {"response_model": LinkCreated, "status_code": 201, "responses": err(401, 403, 404)}),
        ("DELETE", f"{base}/links/{{link_id}}", revoke_link,
         {"status_code": 204, "response_class": Response, "responses": err(401, 403, 404)}),
    ]
    for method, path, fn, kw in routes:
        fn.__name__ = f"{fn.__name__}_{otype}"
        router.add_api_route(path, fn, methods=[method], **kw)


for _otype, _plural in (("recording", "recordings"), ("solution", "solutions"),
                        ("comparison", "comparisons")):
    _share_routes(_otype, _plural)


def comparison_for_viewer(db: Database, comp_id: str, mode: str) -> ComparisonPublic:
    """A comparison shows only the solutions its owner may (still) read."""
    with db.session() as s:
        c = s.get(Comparison, comp_id)
        if c is None:
            raise not_found("comparison", comp_id)
        owner, ids = c.owner_id, list(c.solution_ids)
    keep = auth.readable_solution_ids(db, owner, mode, ids)
    return comparisons_store.get(db, comp_id, keep=keep)


@router.get("/shared/{token}", response_model=SharedObject, responses=err(404))
@auth.public
def open_link(token: str, db: DbDep, settings: SettingsDep) -> SharedObject:
    """The object behind an unlisted link (no sign-in). Its series, files, solutions... are read
    with the header ``X-Share-Token: <token>``."""
    ln = auth.find_link(db, token)
    if ln is None:
        raise AppError(404, "not_found", "share link not found or revoked")
    otype, oid = ln.object_type, ln.object_id
    if otype == "recording":
        return SharedObject(object_type=otype, recording=recordings_store.get(db, oid))
    if otype == "solution":
        return SharedObject(object_type=otype, solution=solutions_store.get(db, oid))
    return SharedObject(object_type=otype,
                        comparison=comparison_for_viewer(db, oid, settings.AUTH_MODE))
