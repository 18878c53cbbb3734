"""The local data folder as the store: ``DATA_DIR/<key>`` (the layout of the embedded mode)."""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

from backend.storage.base import ObjectInfo, ObjectStore


class LocalStore(ObjectStore):
    kind = "local"

    def __init__(self, root: Path) -> None:
        self.root = root

    def _path(self, key: str) -> Path:
        if not key or key.startswith("/") or ".." in key.split("/"):
            raise ValueError(f"not a store key: {key!r}")
        return self.root / key

    def put_file(self, key: str, src: Path, move: bool = False) -> None:
        dst = self._path(key)
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{uuid.uuid4().hex}.part")
        try:
            if move:
                os.replace(src, tmp)
            else:
                shutil.copyfile(src, tmp)
            os.replace(tmp, dst)  # atomic within the store's file system
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def put_bytes(self, key: str, data: bytes) -> None:
        dst = self._path(key)
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{uuid.uuid4().hex}.part")
        try:
            tmp.write_bytes(data)
            os.replace(tmp, dst)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def put_tree(self, prefix: str, src_dir: Path) -> None:
        """The whole folder at once: a hidden temp folder beside it, then a rename."""
        final = self._path(prefix.rstrip("/"))
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.with_name(f".{final.name}.{uuid.uuid4().hex}")
        try:
            try:
                os.replace(src_dir, tmp)  # the writer's temp folder is in DATA_DIR/tmp
            except OSError:
                shutil.copytree(src_dir, tmp)
            if final.exists():
                shutil.rmtree(final)
            os.replace(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def exists(self, key: str) -> bool:
        return self._path(key).is_file()

    def local_path(self, key: str) -> Path:
        p = self._path(key)
        if not p.is_file():
            raise FileNotFoundError(key)
        return p

    def get_bytes(self, key: str) -> bytes:
        return self._path(key).read_bytes()

    def delete(self, key: str) -> None:
        p = self._path(key)
        p.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            p.parent.rmdir()  # an empty blobs/<ab>/ or results/<id>/ folder

    def delete_prefix(self, prefix: str) -> int:
        d = self._path(prefix.rstrip("/"))
        if d.is_file():
            d.unlink()
            return 1
        if not d.is_dir():
            return 0
        n = sum(1 for p in d.rglob("*") if p.is_file())
        shutil.rmtree(d, ignore_errors=True)
        return n

    def iter_objects(self, prefix: str = "") -> Iterator[ObjectInfo]:
        base = self._path(prefix.rstrip("/")) if prefix else self.root
        if not base.is_dir():
            return
        for p in base.rglob("*"):
            if not p.is_file() or any(part.startswith(".") for part in
                                      p.relative_to(self.root).parts):
                continue  # hidden: temp files of writers in progress
            try:
                st = p.stat()
            except OSError:
                continue
            yield ObjectInfo(p.relative_to(self.root).as_posix(), st.st_size, st.st_mtime)

    def describe(self) -> str:
        return f"local folder {self.root}"
