"""The storage interface: a flat key space of immutable-once-written objects."""

from __future__ import annotations

import abc
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


class StorageUnavailableError(OSError):
    """The object store did not answer (connection refused or lost, 5xx, timeout). An OSError,
    so the upload path's handling of I/O failures (503 ``storage_unavailable``) applies."""


@dataclass(frozen=True)
class ObjectInfo:
    key: str
    size_bytes: int
    modified_s: float  # POSIX time of the last write


class ObjectStore(abc.ABC):
    """Keys are ``/``-separated relative paths (backend.storage.keys). Writers never expose a
    half-written object: a key either holds a complete object or does not exist."""

    #: "local" | "s3"
    kind: str = ""

    @abc.abstractmethod
    def put_file(self, key: str, src: Path, move: bool = False) -> None:
        """Store the file ``src`` under ``key`` (streamed; ``move``: ``src`` may be consumed)."""

    @abc.abstractmethod
    def put_bytes(self, key: str, data: bytes) -> None:
        """Store a small object."""

    def put_tree(self, prefix: str, src_dir: Path) -> None:
        """Store every file of ``src_dir`` under ``prefix`` (``prefix/<name>``), replacing what
        was under ``prefix`` before."""
        self.delete_prefix(prefix)
        for p in sorted(src_dir.iterdir()):
            if p.is_file():
                self.put_file(prefix + p.name, p, move=True)

    @abc.abstractmethod
    def exists(self, key: str) -> bool:
        ...

    @abc.abstractmethod
    def local_path(self, key: str) -> Path:
        """A local file with the object's content (the object itself for the local folder, a
        cached copy for a bucket). FileNotFoundError when there is no such object."""

    @abc.abstractmethod
    def get_bytes(self, key: str) -> bytes:
        """A small object's content; FileNotFoundError when there is none."""

    @abc.abstractmethod
    def delete(self, key: str) -> None:
        """Remove the object (no error when it is not there)."""

    @abc.abstractmethod
    def delete_prefix(self, prefix: str) -> int:
        """Remove every object under ``prefix``; returns how many."""

    @abc.abstractmethod
    def iter_objects(self, prefix: str = "") -> Iterator[ObjectInfo]:
        """Every complete object under ``prefix``."""

    def abort_stale_uploads(self, older_than_s: float) -> int:
        """Abort unfinished multipart uploads older than ``older_than_s`` (bucket only)."""
        return 0

    def describe(self) -> str:
        return self.kind
