"""Jobs woken across processes and hosts on PostgreSQL: LISTEN/NOTIFY on one channel.

Every insert of a queued job row sends ``pg_notify(JOBS_CHANNEL, "<host>:<pid>|<job id>")`` in
the inserting transaction (``backend.models``), so the notification is delivered on commit,
never before the row is visible, and dropped with a rollback. A worker outside this process's
pool (``python -m backend worker`` on another host, the pool of another API server) waits on
the channel instead of sleeping through its fallback poll. The database stays the source of
truth: a notification only says "look now"; the claim is still the conditional UPDATE, and the
fallback poll covers a listener that lost its connection. SQLite has no such channel: one host,
the pool's own semaphore (``backend.jobs.wakeup``).
"""

from __future__ import annotations

import contextlib
import logging
import time
from typing import Any

from sqlalchemy.engine import make_url

from backend.models import JOBS_CHANNEL, sender_id

log = logging.getLogger(__name__)


def is_postgresql(database_url: str) -> bool:
    return make_url(database_url).get_backend_name() == "postgresql"


def _conninfo(database_url: str) -> str:
    """The SQLAlchemy URL as a libpq URL (same host, user, database and options)."""
    return make_url(database_url).set(drivername="postgresql").render_as_string(
        hide_password=False)


class JobListener:
    """One dedicated autocommit connection LISTENing on the jobs channel. ``wait`` returns the
    job ids announced by other processes (``ignore``: sender ids whose jobs this process learns
    of otherwise, e.g. its own pool), or [] after ``timeout_s``; a broken connection is
    reopened at the next call (until then ``wait`` sleeps, as the fallback poll would)."""

    def __init__(self, database_url: str, ignore: Any = None) -> None:
        self._conninfo = _conninfo(database_url)
        self._conn: Any = None
        self._ignore = ignore or (lambda sender: False)

    def _connect(self) -> Any:
        import psycopg

        conn = psycopg.connect(self._conninfo, autocommit=True, connect_timeout=5)
        conn.execute(f"LISTEN {JOBS_CHANNEL}")
        return conn

    def wait(self, timeout_s: float) -> list[str]:
        t_end = time.monotonic() + timeout_s
        try:
            if self._conn is None:
                self._conn = self._connect()
            payloads = [n.payload for n in self._conn.notifies(timeout=timeout_s, stop_after=1)]
            if payloads:  # whatever else arrived with it (a sweep queues its chunks at once)
                payloads += [n.payload for n in self._conn.notifies(timeout=0.01)]
        except Exception as exc:  # noqa: BLE001 - any database error: fall back to the poll
            log.warning("job notifications unavailable (%s): polling", exc)
            self.close()
            time.sleep(max(0.0, t_end - time.monotonic()))
            return []
        out = []
        for payload in payloads:
            sender, _, job_id = payload.rpartition("|")
            if job_id and not self._ignore(sender):
                out.append(job_id)
        return out

    def close(self) -> None:
        if self._conn is not None:
            with contextlib.suppress(Exception):  # closing a broken connection
                self._conn.close()
            self._conn = None


def own_senders(pids: Any) -> Any:
    """A predicate for ``JobListener(ignore=...)``: senders that are this host's process or one
    of ``pids()`` (a pool's workers, whose jobs wake the pool through its semaphore)."""
    def ignore(sender: str) -> bool:
        host, _, pid = sender.rpartition(":")
        me_host, _, me_pid = sender_id().rpartition(":")
        return host == me_host and (pid == me_pid or pid in {str(p) for p in pids()})
    return ignore
