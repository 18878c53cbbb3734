"""Strict JSON for every document the CLI and the service write: no NaN, no Infinity.

Python's ``json`` writes ``NaN`` and ``Infinity`` by default, which no strict JSON parser
reads. ``finite_json`` turns a document into plain JSON values: numpy scalars and arrays into
Python numbers and lists, and every non-finite float into ``null``. A non-finite value under a
key of an object gets its reason beside it, under ``<key>_null_reason`` (``"not finite:
nan"``), unless the object already gives one there. ``dumps`` then serialises with
``allow_nan=False``, so nothing non-finite can slip through; ``loads_strict`` is the parser the
tests hold every output to.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NULL_REASON_SUFFIX", "dumps", "finite_json", "loads_strict", "write_json"]

NULL_REASON_SUFFIX = "_null_reason"


def _reason(v: float) -> str:
    return f"not finite: {'nan' if math.isnan(v) else ('+inf' if v > 0 else '-inf')}"


def _float(x: Any) -> float | None:
    """x as a float when it is a (numpy) float, else None."""
    if isinstance(x, float | np.floating):
        return float(x)
    return None


def finite_json(x: Any) -> Any:
    """A JSON-able copy of ``x``: numpy -> Python, non-finite floats -> None (with a reason
    beside them in objects), tuples -> lists, keys -> str."""
    if isinstance(x, Mapping):
        out: dict[str, Any] = {}
        for k, v in x.items():
            key = str(k)
            f = _float(v)
            if f is not None and not math.isfinite(f):
                out[key] = None
                reason_key = key + NULL_REASON_SUFFIX
                if reason_key not in x:
                    out[reason_key] = _reason(f)
                continue
            out[key] = finite_json(v)
        return out
    if isinstance(x, list | tuple):
        return [finite_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return finite_json(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    f = _float(x)
    if f is not None:
        return f if math.isfinite(f) else None
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    return x


def dumps(doc: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``doc`` (``finite_json`` first; ``allow_nan=False`` as the guard)."""
    return json.dumps(finite_json(doc), indent=indent, allow_nan=False)


def write_json(path: Path | str, doc: Any, *, indent: int | None = 2) -> None:
    """Write ``doc`` as strict JSON, atomically: a temp file beside ``path``, then rename, so
    that a reader never sees half a document."""
    path = Path(path)
    text = dumps(doc, indent=indent) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (non-finite number)")


def loads_strict(text: str | bytes) -> Any:
    """Parse JSON, refusing ``NaN``, ``Infinity`` and ``-Infinity``."""
    return json.loads(text, parse_constant=_refuse_constant)
