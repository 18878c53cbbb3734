"""The object keys of the store (the same layout under DATA_DIR and in a bucket).

    blobs/<ab>/<sha256>                    an uploaded file, content-addressed
    processed/<recording id>/<series>.parquet, preprocessed.pkl
    results/<solution id>/<table>.parquet
    chunks/<chunk target id>/spec.json, rows.json   one part of a sweep split over workers
"""

from __future__ import annotations

import re

_SHA = re.compile(r"^[0-9a-f]{64}$")
_ID = re.compile(r"^[0-9a-zA-Z_-]{1,64}$")

BLOBS = "blobs"
PROCESSED = "processed"
RESULTS = "results"
CHUNKS = "chunks"
TOP_LEVEL = (BLOBS, PROCESSED, RESULTS, CHUNKS)


def _id(ident: str) -> str:
    if not _ID.match(ident):
        raise ValueError(f"not a stored object id: {ident!r}")
    return ident


def blob(sha256: str) -> str:
    if not _SHA.match(sha256):
        raise ValueError(f"not a sha256 hex digest: {sha256!r}")
    return f"{BLOBS}/{sha256[:2]}/{sha256}"


def processed(recording_id: str, name: str = "") -> str:
    return f"{PROCESSED}/{_id(recording_id)}/{name}"


def result(solution_id: str, name: str = "") -> str:
    return f"{RESULTS}/{_id(solution_id)}/{name}"


def chunk(target_id: str, name: str = "") -> str:
    return f"{CHUNKS}/{_id(target_id)}/{name}"
