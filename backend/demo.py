"""DEMO=1: on first start with an empty database, simulate a ~8 minute run, ingest it through
the upload code, and queue two solutions (1 s and 4 s carrier-phase updates)."""

from __future__ import annotations

import logging

from sqlalchemy import func, select

from backend.config import Settings
from backend.db import Database
from backend.ingest import ingest_folder
from backend.jobs.dispatch import notify
from backend.jobs.tasks import code_version
from backend.models import Job, Recording
from backend.store import solutions

log = logging.getLogger(__name__)

DEMO_CONFIGS = [
    ("carrier phase, 1 s updates",
     {"gps_solution": "carrier_phase", "update": {"every_s": 1.0}}),
    ("carrier phase, 4 s updates",
     {"gps_solution": "carrier_phase", "update": {"every_s": 4.0}}),
]


def create_demo_if_empty(db: Database, settings: Settings, duration_s: float = 480.0) -> str | None:
    with db.session() as s:
        if (s.scalar(select(func.count()).select_from(Recording)) or 0) > 0:
            return None
    from fusion.pipeline import parse_config
    from fusion.simulate import SimParams, simulate_run

    out = settings.DATA_DIR / "demo"
    if not (out / "run.json").exists():
        log.info("simulating the demo recording into %s", out)
        simulate_run(out, SimParams(duration_s=duration_s))
    rec_id, _ = ingest_folder(db, settings, out, name="demo (simulated, 8 min)",
                              tags=["demo", "simulated"])
    items = [(name, parse_config(cfg).to_dict()) for name, cfg in DEMO_CONFIGS]
    _, job_ids = solutions.create_many(db, settings, rec_id, items, code_version())
    with db.session() as s:
        job_ids += list(s.scalars(select(Job.id).where(Job.recording_id == rec_id,
                                                       Job.kind == "process")))
    notify(settings, job_ids)
    return rec_id
