"""Upload of a recording: stream multipart parts to DATA_DIR/tmp, validate with fusion, store.

Nothing of a rejected upload stays behind: the staging folder is always removed, blobs created
by a failed transaction are removed again and no rows are committed.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import hashlib
import json
import logging
import os
import shutil
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from python_multipart.multipart import MultipartParser, parse_options_header
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.requests import Request

from backend import blobs
from backend.config import Settings
from backend.db import Database
from backend.errors import AppError
from backend.models import Job, JobKind, Recording, RecordingFile, RecordingStatus
from backend.security import bad_text, json_depth_exceeds

log = logging.getLogger(__name__)

MAX_FIELD_BYTES = 1024 * 1024


def too_large(limit_mb: float) -> AppError:
    return AppError(413, "payload_too_large",
                    f"upload exceeds the limit of {limit_mb:g} MB (MAX_UPLOAD_MB)")


def storage_error(exc: OSError, what: str) -> AppError:
    """507 when the disk (or quota) is full, 503 for other I/O failures of the server."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return AppError(507, "insufficient_storage",
                        f"the server has no space left to store {what}; nothing was stored. "
                        "Try again later or ask the operator to free space in DATA_DIR")
    return AppError(503, "storage_unavailable",
                    f"the server could not write {what} ({exc.strerror or exc}); nothing was "
                    "stored. Try again later")


ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06", b"PK\x07\x08")
ARCHIVE_SUFFIXES = (".zip", ".tar", ".tar.gz", ".tgz", ".7z", ".rar", ".gz", ".bz2", ".xz")


def refuse_archive(name: str) -> AppError:
    return AppError(415, "unsupported_media_type",
                    f"{name}: archives (zip, tar, ...) are not accepted; upload the files of the "
                    "run folder itself as files[]", [{"file": name, "message": "archive"}])


def check_fields(fields: dict[str, str], settings: Settings) -> None:
    """Length limits of the form fields name and tags (422 naming the field)."""
    check_name(fields.get("name"), settings)
    if "tags" in fields:
        check_tags(parse_tags(fields["tags"]), settings)


def check_name(name: str | None, settings: Settings) -> None:
    """A recording name within MAX_NAME_CHARS, without control characters (422 naming the
    field)."""
    if name is not None and (why := bad_text(name)):
        raise AppError(422, "validation_error", f"name: {why}",
                       [{"field": "name", "message": why}])
    if name is not None and len(name) > settings.MAX_NAME_CHARS:
        raise AppError(422, "validation_error",
                       f"name: {len(name)} characters, at most {settings.MAX_NAME_CHARS} allowed "
                       "(MAX_NAME_CHARS)", [{"field": "name", "message": "too long"}])


def check_tags(tags: list[str], settings: Settings) -> None:
    """At most MAX_TAGS tags of at most MAX_TAG_CHARS characters (422 naming the tag)."""
    if len(tags) > settings.MAX_TAGS:
        raise AppError(422, "validation_error",
                       f"tags: {len(tags)} tags, at most {settings.MAX_TAGS} allowed "
                       "(MAX_TAGS)", [{"field": "tags", "message": "too many tags"}])
    for i, t in enumerate(tags):
        if why := bad_text(t):
            raise AppError(422, "validation_error", f"tags[{i}]: {why}",
                           [{"field": f"tags[{i}]", "message": why}])
        if len(t) > settings.MAX_TAG_CHARS:
            raise AppError(422, "validation_error",
                           f"tags[{i}]: {len(t)} characters, at most "
                           f"{settings.MAX_TAG_CHARS} allowed (MAX_TAG_CHARS)",
                           [{"field": f"tags[{i}]", "message": "tag too long"}])


MAX_FILE_NAME_BYTES = 255  # NAME_MAX of the file systems the staging folder lives on


def safe_basename(raw: str) -> str:
    """Only the base name of a client file name; refuse names that cannot be a plain file:
    empty, ``.``/``..``, control characters (NUL ...), longer than 255 bytes in UTF-8."""
    name = raw.replace("\\", "/").rsplit("/", 1)[-1].strip()
    why = bad_text(name)
    if not name or name in (".", ".."):
        why = "not a file name"
    elif why is None and len(name.encode("utf-8")) > MAX_FILE_NAME_BYTES:
        why = (f"{len(name.encode('utf-8'))} bytes in UTF-8, at most {MAX_FILE_NAME_BYTES} "
               "allowed")
    if why is not None:
        raise AppError(422, "input_format", f"invalid file name {raw!r}: {why}",
                       [{"file": raw, "field": "files", "message": f"invalid file name: {why}"}])
    return name


def check_json_document(name: str, size: int, read: Callable[[], bytes], settings: Settings,
                        what: str = "file") -> None:
    """An uploaded JSON document (a ``.json`` file, a ``*_json`` form field) within
    MAX_JSON_KB and MAX_JSON_DEPTH, so no reader meets a RecursionError (422 / 413 naming
    it). ``read`` is called only when the size is within the limit."""
    if size > settings.MAX_JSON_KB * 1024:
        raise AppError(413, "payload_too_large",
                       f"{name}: JSON documents are limited to {settings.MAX_JSON_KB} KiB "
                       "(MAX_JSON_KB)", [{what: name, "message": "too large"}])
    if json_depth_exceeds(read(), settings.MAX_JSON_DEPTH):
        why = f"nested deeper than {settings.MAX_JSON_DEPTH} levels (MAX_JSON_DEPTH)"
        raise AppError(422, "input_format", f"{name}: {why}", [{what: name, "message": why}])


@dataclass
class StagedFile:
    name: str
    path: Path
    sha256: str
    size_bytes: int


@dataclass
class StagedUpload:
    root: Path
    run_dir: Path
    files: dict[str, StagedFile] = field(default_factory=dict)
    fields: dict[str, str] = field(default_factory=dict)
    preprocess_check: bool = True
    check_workers: int = 1  # upload checks that may run at once (the job worker count)

    def cleanup(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)

    def add_bytes(self, name: str, data: bytes) -> None:
        if name in self.files:
            raise AppError(422, "input_format", f"duplicate file {name!r} in the upload",
                           [{"file": name, "message": "duplicate file name"}])
        p = self.run_dir / name
        p.write_bytes(data)
        self.files[name] = StagedFile(name, p, hashlib.sha256(data).hexdigest(), len(data))


# Staging folders are named tmp/upload-<owner>-<random>, where <owner> is a random id of the
# process that made them; the process holds an exclusive flock on DATA_DIR/locks/staging-<owner>
# for its whole life. The kernel drops the lock when the process dies (SIGKILL, power cut), so
# at start a server removes exactly the staging folders whose owner is gone, never those of a
# live server sharing the DATA_DIR.
_owner_lock = threading.Lock()
_owner: dict[Path, tuple[str, int]] = {}


def _locks_dir(settings: Settings) -> Path:
    return settings.DATA_DIR / "locks"


def staging_owner(settings: Settings) -> str:
    """This process's owner id for ``settings.DATA_DIR`` (its lock taken on first use)."""
    import fcntl

    key = settings.DATA_DIR.resolve()
    with _owner_lock:
        if key in _owner:
            return _owner[key][0]
        _locks_dir(settings).mkdir(parents=True, exist_ok=True)
        oid = uuid.uuid4().hex[:16]
        fd = os.open(_locks_dir(settings) / f"staging-{oid}", os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        _owner[key] = (oid, fd)
        return oid


def remove_dead_staging(settings: Settings) -> tuple[int, int]:
    """Remove the staging folders (tmp/upload-*) of processes that are gone: those whose
    owner's lock can be taken, and those without an owner lock (older naming). Returns
    (folders removed, bytes freed)."""
    import fcntl

    if not settings.tmp_dir.is_dir():
        return 0, 0
    mine = _owner.get(settings.DATA_DIR.resolve(), ("", -1))[0]
    live: set[str] = {mine} if mine else set()
    dead_locks: list[tuple[Path, int]] = []
    locks = _locks_dir(settings)
    for lk in (sorted(locks.glob("staging-*")) if locks.is_dir() else []):
        oid = lk.name.removeprefix("staging-")
        if oid == mine:
            continue
        try:
            fd = os.open(lk, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held: its owner is alive
            os.close(fd)
            live.add(oid)
            continue
        dead_locks.append((lk, fd))
    n = freed = 0
    for d in settings.tmp_dir.glob("upload-*"):
        parts = d.name.split("-")
        if len(parts) == 3 and parts[1] in live:
            continue
        freed += sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
        shutil.rmtree(d, ignore_errors=True)
        n += 1
    for lk, fd in dead_locks:
        lk.unlink(missing_ok=True)
        os.close(fd)
    return n, freed


def new_staging(settings: Settings) -> StagedUpload:
    settings.tmp_dir.mkdir(parents=True, exist_ok=True)
    root = settings.tmp_dir / f"upload-{staging_owner(settings)}-{uuid.uuid4().hex}"
    run_dir = root / "run"
    run_dir.mkdir(parents=True)
    return StagedUpload(root=root, run_dir=run_dir,
                        preprocess_check=settings.UPLOAD_PREPROCESS_CHECK,
                        check_workers=max(1, settings.WORKERS))


def open_staging_file(path: Path) -> BinaryIO:
    """The file an uploaded part streams into (tests replace it to simulate a full disk)."""
    return open(path, "wb")  # noqa: SIM115


class _PartSink:
    """Receives the parser's callbacks; writes file parts straight to disk, hashing them."""

    def __init__(self, staged: StagedUpload, limit_bytes: int, limit_mb: float,
                 settings: Settings | None = None) -> None:
        self.staged = staged
        self.limit_bytes = limit_bytes
        self.limit_mb = limit_mb
        self.settings = settings or Settings()
        self.n_files = 0
        self.total = 0
        self._hname = b""
        self._hval = b""
        self._headers: dict[bytes, bytes] = {}
        self._field: str | None = None
        self._fname: str | None = None
        self._fh: BinaryIO | None = None
        self._hash: Any = None
        self._size = 0
        self._buf = bytearray()

    def callbacks(self) -> dict[str, Any]:
        return {
            "on_part_begin": self.part_begin,
            "on_header_field": lambda d, s, e: self._hf(d[s:e]),
            "on_header_value": lambda d, s, e: self._hv(d[s:e]),
            "on_header_end": self.header_end,
            "on_headers_finished": self.headers_finished,
            "on_part_data": self.part_data,
            "on_part_end": self.part_end,
        }

    def _hf(self, b: bytes) -> None:
        self._hname += b

    def _hv(self, b: bytes) -> None:
        self._hval += b

    def part_begin(self) -> None:
        self._headers = {}
        self._field = self._fname = None
        self._fh = None
        self._buf = bytearray()

    def header_end(self) -> None:
        self._headers[self._hname.lower()] = self._hval
        self._hname = self._hval = b""

    def headers_finished(self) -> None:
        _, params = parse_options_header(self._headers.get(b"content-disposition", b""))
        self._field = params.get(b"name", b"").decode("utf-8", "replace")
        fname = params.get(b"filename")
        if fname is not None:
            name = safe_basename(fname.decode("utf-8", "replace"))
            self.n_files += 1
            if self.n_files > self.settings.MAX_UPLOAD_FILES:
                raise AppError(413, "payload_too_large",
                               f"more than {self.settings.MAX_UPLOAD_FILES} files in one upload "
                               "(MAX_UPLOAD_FILES)")
            if name.lower().endswith(ARCHIVE_SUFFIXES):
                raise refuse_archive(name)
            if name in self.staged.files:
                raise AppError(422, "input_format", f"duplicate file {name!r} in the upload",
                               [{"file": name, "message": "duplicate file name"}])
            self._fname = name
            self._fh = open_staging_file(self.staged.run_dir / name)
            self._hash = hashlib.sha256()
            self._size = 0

    def part_data(self, data: bytes, start: int, end: int) -> None:
        n = end - start
        self.total += n
        if self.total > self.limit_bytes:
            raise too_large(self.limit_mb)
        chunk = data[start:end]
        if self._fh is not None:
            if self._size == 0 and chunk[:4] in ZIP_MAGIC and self._fname is not None:
                raise refuse_archive(self._fname)
            self._fh.write(chunk)
            self._hash.update(chunk)
            self._size += n
        else:
            self._buf += chunk
            if len(self._buf) > MAX_FIELD_BYTES:
                raise AppError(413, "payload_too_large",
                               f"form field {self._field!r} exceeds {MAX_FIELD_BYTES} bytes")

    def part_end(self) -> None:
        if self._fh is not None and self._fname is not None:
            self._fh.close()
            if self._fname.lower().endswith(".json"):
                check_json_document(self._fname, self._size,
                                    (self.staged.run_dir / self._fname).read_bytes,
                                    self.settings)
            self.staged.files[self._fname] = StagedFile(
                self._fname, self.staged.run_dir / self._fname, self._hash.hexdigest(),
                self._size)
            self._fh = None
        elif self._field:
            self.staged.fields[self._field] = self._buf.decode("utf-8", "replace")
            if self._field.endswith("_json"):
                buf = bytes(self._buf)
                check_json_document(self._field, len(buf), lambda: buf, self.settings, "field")
            check_fields(self.staged.fields, self.settings)  # before the rest is read

    def close(self) -> None:
        if self._fh is not None:
            with contextlib.suppress(OSError):
                self._fh.close()
            self._fh = None


async def receive_multipart(request: Request, settings: Settings) -> StagedUpload:
    """Stream the request body into a staging folder (file parts on disk, fields in memory)."""
    limit = settings.max_upload_bytes
    clen = request.headers.get("content-length")
    if clen is not None and clen.isdigit() and int(clen) > limit:
        raise too_large(settings.MAX_UPLOAD_MB)
    ctype, params = parse_options_header(request.headers.get("content-type", ""))
    if ctype != b"multipart/form-data" or b"boundary" not in params:
        raise AppError(415, "unsupported_media_type",
                       "expected multipart/form-data with files[] of the run folder")
    try:
        staged = new_staging(settings)
    except OSError as exc:
        raise storage_error(exc, "the upload") from exc
    sink = _PartSink(staged, limit, settings.MAX_UPLOAD_MB, settings)
    parser = MultipartParser(params[b"boundary"], sink.callbacks())  # type: ignore[arg-type]
    try:
        async for chunk in request.stream():
            parser.write(chunk)
        parser.finalize()
    except AppError:
        sink.close()
        staged.cleanup()
        raise
    except OSError as exc:  # disk full / not writable while staging
        sink.close()
        staged.cleanup()
        raise storage_error(exc, "the upload") from exc
    except Exception as exc:  # malformed multipart
        sink.close()
        staged.cleanup()
        raise AppError(400, "bad_request", f"malformed multipart body: {exc}") from exc
    sink.close()
    return staged


def parse_tags(raw: str | None) -> list[str]:
    if raw is None or not raw.strip():
        return []
    raw = raw.strip()
    if raw.startswith("["):
        try:
            val = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise AppError(422, "validation_error", f"tags: not a JSON list ({exc.msg})",
                           [{"field": "tags", "message": "not a JSON list"}]) from exc
        if not isinstance(val, list) or not all(isinstance(t, str) for t in val):
            raise AppError(422, "validation_error", "tags: must be a list of strings",
                           [{"field": "tags", "message": "must be a list of strings"}])
        tags = val
    else:
        tags = raw.split(",")
    return sorted({t.strip() for t in tags if t.strip()})


def bundle_hash(files: dict[str, StagedFile]) -> str:
    """sha256 over the sorted (name, sha256) pairs of the bundle."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(f"{name}\t{files[name].sha256}\n".encode())
    return h.hexdigest()


def upload_field(metadata_file: str) -> str:
    """The form field that may carry a format's metadata document (run.json -> run_json)."""
    return metadata_file.replace(".", "_")


def describe_formats() -> list[dict[str, Any]]:
    """The core's format registry as GET /formats returns it (+ the upload form field)."""
    from fusion.formats import describe

    return [{**d, "upload_field": upload_field(d["metadata_file"])} for d in describe()]


def _dotted(doc: dict[str, Any], key: str) -> Any:
    cur: Any = doc
    for part in key.split("."):
        if not isinstance(cur, dict):
            return None
        cur = cur.get(part)
    return cur


def file_roles(entry: Any, doc: dict[str, Any]) -> dict[str, str]:
    """File name -> role: 'metadata' for the format's metadata file, else the metadata key that
    names the file (the roles the registry declares)."""
    roles = {entry.metadata_file: "metadata"}
    for role in entry.roles:
        named = _dotted(doc, role.key)
        for fname in (named if isinstance(named, list) else [named]):
            if isinstance(fname, str):
                roles.setdefault(fname, role.key)
    return roles


@dataclass
class Validated:
    """A staged upload that passed the check: its format, metadata document and (with the
    preprocessing check) the file holding the preprocessed recording."""

    entry: Any
    doc: dict[str, Any]
    preprocessed: Path | None = None


PREPROCESSED_FILE = "preprocessed.pkl"


def validate_staged(staged: StagedUpload,
                    preprocess_check: bool | None = None) -> Validated:
    """Check the bundle with the format registry's reader (fusion.formats.load_recording) and
    (``preprocess_check``) its preprocessing (time sync, rest phase, calibration, GPS overlap),
    whose result is kept for the processing job. Raises InputFormatError / ProcessingError
    (422) naming the file."""
    from fusion.errors import InputFormatError
    from fusion.formats import FORMATS, detect

    for e in FORMATS.values():
        text = staged.fields.get(upload_field(e.metadata_file))
        if text is not None and text.strip():
            staged.add_bytes(e.metadata_file, text.encode("utf-8"))
    entry = detect(staged.run_dir)
    meta = entry.metadata_file
    try:
        doc = json.loads(staged.files[meta].path.read_text("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        line = getattr(exc, "lineno", None)
        raise InputFormatError(f"not valid JSON: {exc}", file=meta, line=line) from exc
    if not isinstance(doc, dict):
        raise InputFormatError("must be a JSON object", file=meta, line=1)
    with_pre = staged.preprocess_check if preprocess_check is None else preprocess_check
    out = staged.root / PREPROCESSED_FILE if with_pre else None
    check_recording(staged.run_dir, sorted(staged.files), with_pre,
                    str(out) if out is not None else None, workers=staged.check_workers)
    return Validated(entry, doc, out if out is not None and out.is_file() else None)


def _check_here(run_dir: str, names: list[str], with_preprocess: bool,
                out: str | None = None) -> dict[str, Any] | None:
    """load_recording (+ preprocess, kept in ``out`` as the solve jobs' cache): None when good,
    else the error as a plain dict (fusion's exceptions carry keyword fields that do not
    survive pickling between processes)."""
    from fusion.errors import InputFormatError, ProcessingError
    from fusion.formats import load_recording, preprocess

    try:
        rec = load_recording(Path(run_dir), {n: n for n in names})
        if with_preprocess:
            # ~1 s for a 12-minute run: a recording that cannot be processed (no PPS, no
            # marker, marker outside, no rest phase, no GPS overlap) is refused now, and
            # nothing is stored; the result is the processing job's
            pre = preprocess(rec)
            if out is not None:
                from backend.jobs.tasks import write_preprocessed

                write_preprocessed(Path(out), pre)
    except InputFormatError as exc:
        return {"kind": "input_format", **exc.to_dict()}
    except ProcessingError as exc:
        return {"kind": "processing", "message": exc.message, "file": exc.file}
    return None


_pool: Any = None
_pool_lock = threading.Lock()


def _check_pool(workers: int = 1) -> Any:
    """Spawned processes for the upload checks, as many as job workers (fixed when the pool is
    first made): the numerics run outside the server's GIL (reads stay fast during uploads),
    in parallel, and with CPU bounded like the job workers'."""
    global _pool
    with _pool_lock:
        if _pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            from backend.procwatch import exit_with_parent

            _pool = ProcessPoolExecutor(max_workers=max(1, workers),
                                        mp_context=mp.get_context("spawn"),
                                        initializer=exit_with_parent, initargs=(os.getpid(),))
            atexit.register(_pool.shutdown, wait=True, cancel_futures=True)
        return _pool


def _warm_check() -> bool:
    """In a check process: the readers and preprocessing imported and their kernels loaded, so
    the first upload's check pays for neither."""
    import fusion.formats  # noqa: F401 - the readers and preprocess of every format
    from backend.jobs import tasks  # noqa: F401 - writing the preprocessed cache
    from fusion.warmup import warmup

    warmup()
    return True


def warm_check_pool(workers: int = 1) -> list[Any]:
    """Start the check processes now and warm each (futures that finish when they are)."""
    pool = _check_pool(workers)
    return [pool.submit(_warm_check) for _ in range(max(1, workers))]


def check_recording(run_dir: Path, names: list[str], with_preprocess: bool,
                    out: str | None = None, workers: int = 1) -> None:
    """Raise InputFormatError / ProcessingError when the staged recording is not usable; with
    ``out``, the preprocessed recording is written there."""
    from concurrent.futures.process import BrokenProcessPool

    from fusion.errors import InputFormatError, ProcessingError

    global _pool
    try:
        err = _check_pool(workers).submit(_check_here, str(run_dir), names, with_preprocess,
                                   out).result()
    except (BrokenProcessPool, OSError, RuntimeError):  # the check process died: run it here
        log.warning("upload check process failed; checking in the server", exc_info=True)
        with _pool_lock:
            _pool = None
        err = _check_here(str(run_dir), names, with_preprocess, out)
    if err is None:
        return
    if err.pop("kind") == "input_format":
        raise InputFormatError(err.pop("message"), **err)
    raise ProcessingError(err["message"], file=err.get("file"))


def store_recording(db: Database, settings: Settings, staged: StagedUpload,
                    checked: Validated, name: str | None,
                    tags: list[str], owner_id: str | None = None) -> tuple[str, bool]:
    """Move blobs into the store and create the rows + processing job in one transaction; the
    check's preprocessed recording goes where the jobs look for it before the job can run.

    Returns (recording id, created). A bundle the same owner uploaded before returns its
    existing id (another owner's upload of the same bundle is a new recording).
    """
    from backend.jobs.tasks import cache_key
    from backend.storage import get_store

    store = get_store(settings)
    run_doc = checked.doc
    bhash = bundle_hash(staged.files)
    same = (Recording.bundle_sha256 == bhash,
            Recording.owner_id.is_(None) if owner_id is None else Recording.owner_id == owner_id)
    with db.session() as s:
        existing = s.scalar(select(Recording.id).where(*same))
    if existing is not None:
        return existing, False
    roles = file_roles(checked.entry, run_doc)
    created_blobs: list[str] = []
    cache: str | None = None
    try:
        try:
            for f in staged.files.values():
                if blobs.put(store, f.path, f.sha256):
                    created_blobs.append(f.sha256)
            with db.session() as s:
                rec = Recording(
                    name=(name or run_doc.get("name") or staged.fields.get("folder")
                          or "recording"),
                    tags=tags, status=RecordingStatus.pending, bundle_sha256=bhash,
                    run_json=run_doc, series_names=[], owner_id=owner_id,
                )
                rec.files = [RecordingFile(name=f.name, sha256=f.sha256,
                                           size_bytes=f.size_bytes,
                                           role=roles.get(f.name, "other"))
                             for f in sorted(staged.files.values(), key=lambda f: f.name)]
                s.add(rec)
                s.flush()
                if checked.preprocessed is not None:  # in place before the job is committed
                    cache = cache_key(rec.id)
                    store.put_file(cache, checked.preprocessed, move=True)
                s.add(Job(kind=JobKind.process, target_id=rec.id, recording_id=rec.id,
                          timeout_s=settings.JOB_TIMEOUT_S))
                rec_id = rec.id
            return rec_id, True
        except BaseException:
            if cache is not None:  # the recording was not stored (else the collector's)
                with contextlib.suppress(OSError):
                    store.delete(cache)
            raise
    except IntegrityError:
        # the same bundle was stored concurrently: return that one
        _drop_unreferenced(db, settings, created_blobs)
        with db.session() as s:
            existing = s.scalar(select(Recording.id).where(*same))
        if existing is None:
            raise
        return existing, False
    except OSError as exc:  # disk full while moving blobs into the store
        _drop_unreferenced(db, settings, created_blobs)
        raise storage_error(exc, "the recording") from exc
    except OperationalError as exc:  # the database went away between validation and commit
        _drop_unreferenced(db, settings, created_blobs)
        raise AppError(503, "database_unavailable",
                       "the database is not reachable; nothing was stored. Try again later"
                       ) from exc
    except BaseException:
        _drop_unreferenced(db, settings, created_blobs)
        raise


def _drop_unreferenced(db: Database, settings: Settings, shas: list[str]) -> None:
    if not shas:
        return
    try:
        with db.session() as s:
            used = set(s.scalars(select(RecordingFile.sha256)
                                 .where(RecordingFile.sha256.in_(shas))))
    except OperationalError:  # cannot tell which are referenced: keep them (see reliability.md)
        log.warning("database unreachable: %d new blobs kept until the next cleanup", len(shas))
        return
    from backend.storage import get_store

    store = get_store(settings)
    try:
        for sha in shas:
            if sha not in used:
                blobs.remove(store, sha)
    except OSError:  # the store went away too: the garbage collector removes them later
        log.warning("object store unreachable: new blobs kept until the garbage collector "
                    "runs", exc_info=True)


def ingest_folder(db: Database, settings: Settings, folder: Path, name: str | None = None,
                  tags: list[str] | None = None,
                  owner_id: str | None = None) -> tuple[str, bool]:
    """Ingest a run folder from disk through the same path as an upload (demo, CLI)."""
    staged = new_staging(settings)
    try:
        for p in sorted(folder.iterdir()):
            if p.is_file():
                staged.add_bytes(p.name, p.read_bytes())
        checked = validate_staged(staged)
        return store_recording(db, settings, staged, checked, name or folder.name, tags or [],
                               owner_id)
    finally:
        staged.cleanup()
