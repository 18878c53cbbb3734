"""python -m backend serve | migrate | worker | check | init-storage | gc"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from backend.config import Settings


def _serve(settings: Settings) -> int:
    import uvicorn

    from backend.auth import InsecureConfigError, check_secret_key
    from backend.db import Database
    from backend.jobs import state
    from backend.jobs.dispatch import requeue_all
    from backend.main import create_app

    try:
        check_secret_key(settings)
    except InsecureConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    db = Database(settings.DATABASE_URL)
    from backend.startup import wait_for_database

    if (code := wait_for_database(db, settings)) is not None:  # bounded retries, clear errors
        return code
    settings.ensure_dirs()
    if (code := _init_storage(settings)) != 0:
        return code
    recovered = state.recover_stale(db, stale_after_s=settings.HEARTBEAT_STALE_S)
    for old, new in recovered:
        logging.info("job %s was left running by a dead worker: failed, new attempt %s", old, new)
    pool = None
    if settings.JOB_BACKEND == "local" and settings.WORKERS > 0:
        from backend.jobs.local import LocalWorkerPool

        pool = LocalWorkerPool(settings)
        pool.start()
    elif settings.JOB_BACKEND == "celery":
        requeue_all(settings, db)
    try:
        if settings.DEMO:
            from backend.demo import create_demo_if_empty

            try:
                rec = create_demo_if_empty(db, settings)
                if rec:
                    logging.info("demo recording %s created", rec)
            except Exception:
                logging.exception("could not create the demo recording")
        from backend import ingest
        from backend.readiness import Readiness

        app = create_app(settings, db)
        # GET /ready answers 200 once the workers and the upload-check processes are warm
        app.state.readiness = Readiness(pool, ingest.warm_check_pool(max(1, settings.WORKERS)))
        uvicorn.run(app, host=settings.HOST, port=settings.PORT)
    finally:
        if pool is not None:
            pool.stop()
    return 0


def _init_storage(settings: Settings) -> int:
    """With a bucket (STORAGE_URL): reach it (a few attempts) and create it when missing."""
    if not settings.STORAGE_URL:
        return 0
    from backend.storage import StorageUnavailableError, get_store
    from backend.storage.s3 import S3Store, wait_until_reachable

    store = get_store(settings)
    assert isinstance(store, S3Store)
    try:
        wait_until_reachable(store, settings.DB_CONNECT_ATTEMPTS, settings.DB_CONNECT_BACKOFF_S)
    except StorageUnavailableError as exc:
        print(f"error: {exc}. Is the object store running, and are STORAGE_URL and "
              "S3_ENDPOINT_URL right?", file=sys.stderr)
        return 3
    logging.info("stored files in %s", store.describe())
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m backend")
    sub = p.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("serve", help="check migrations, recover jobs, start workers and the API")
    sp.add_argument("--host")
    sp.add_argument("--port", type=int)
    sub.add_parser("migrate", help="alembic upgrade head on DATABASE_URL")
    sub.add_parser("check", help="exit 0 when the database is at the latest migration")
    wp = sub.add_parser("worker", help="run one local worker in the foreground")
    wp.add_argument("--max-jobs", type=int)
    sub.add_parser("init-storage", help="reach the bucket of STORAGE_URL, create it if missing")
    gp = sub.add_parser("gc", help="remove stored objects no database row references")
    gp.add_argument("--grace-s", type=float, help="default STORAGE_GC_GRACE_S")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings = Settings()
    if args.cmd == "serve":
        if args.host:
            settings.HOST = args.host
        if args.port:
            settings.PORT = args.port
        return _serve(settings)
    if args.cmd == "migrate":
        from backend.db import upgrade_to_head

        upgrade_to_head(settings.DATABASE_URL)
        print(f"database at head: {settings.DATABASE_URL}")
        return 0
    if args.cmd == "check":
        from backend.db import Database, DatabaseNotAtHeadError, check_at_head

        try:
            check_at_head(Database(settings.DATABASE_URL).engine)
        except DatabaseNotAtHeadError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.cmd == "init-storage":
        return _init_storage(settings)
    if args.cmd == "gc":
        from backend.db import Database
        from backend.storage_gc import collect

        rep = collect(Database(settings.DATABASE_URL), settings, args.grace_s)
        print(f"removed {len(rep.removed)} unreferenced objects, kept {rep.kept_young} "
              f"younger than the grace period, aborted {rep.aborted_uploads} uploads")
        return 0
    if args.cmd == "worker":
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        from backend.jobs.local import worker_id_for, worker_loop
        from backend.jobs.pgnotify import JobListener, is_postgresql
        from fusion.warmup import warmup

        settings.ensure_dirs()
        if (code := _init_storage(settings)) != 0:
            return code
        warmup()  # the numba kernels loaded (or compiled) before the first job
        logging.info("worker %s ready", worker_id_for(os.getpid()))
        # PostgreSQL: woken by the jobs channel when a job is queued anywhere; SQLite: the poll
        listener = (JobListener(settings.DATABASE_URL) if is_postgresql(settings.DATABASE_URL)
                    else None)
        worker_loop(settings, max_jobs=args.max_jobs, listener=listener)
        return 0
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
