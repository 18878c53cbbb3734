"""Shared helpers of the JSON readers: loading with line numbers, typed key access."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any

from fusion.errors import InputFormatError
from fusion.io._common import PathLike, decode_text, display, read_bytes


def load_json_object(path: PathLike, display_name: str | None) -> tuple[dict[str, Any], str]:
    """Read a JSON file holding one object. Returns (document, display name)."""
    name = display(path, display_name)
    raw = read_bytes(path, name)
    if not raw.strip():
        raise InputFormatError("empty file: expected a JSON object", file=name)
    text = decode_text(raw, name)
    try:
        doc = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        raise InputFormatError(
            f"not valid JSON: {exc.msg} (column {exc.colno})", file=name, line=exc.lineno
        ) from None
    except ValueError as exc:  # NaN / Infinity literals
        token = str(exc).split(" ", 1)[0]
        at = text.find(token)
        line = text.count("\n", 0, at) + 1 if at >= 0 else None
        raise InputFormatError(str(exc), file=name, line=line) from None
    if not isinstance(doc, dict):
        raise InputFormatError(
            f"expected a JSON object at the top, found {type(doc).__name__}", file=name
        )
    return doc, name


def _refuse_constant(token: str) -> float:
    raise ValueError(f"{token} is not a finite number (JSON has no NaN or Infinity)")


class Doc:
    """Typed access to a JSON object; errors name the dotted key path."""

    def __init__(self, obj: dict[str, Any], source: str, prefix: str = "") -> None:
        self.obj = obj
        self.source = source
        self.prefix = prefix

    def key(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def fail(self, key: str | None, message: str) -> InputFormatError:
        field = self.key(key) if key is not None else (self.prefix.rstrip(".") or None)
        return InputFormatError(message, file=self.source, field=field)

    def has(self, key: str) -> bool:
        return key in self.obj and self.obj[key] is not None

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        required: bool = False,
        nonzero: bool = False,
    ) -> float:
        if not self.has(key):
            if required or default is None:
                raise self.fail(key, "required number missing")
            return default
        return self.check_number(key, self.obj[key], nonzero=nonzero)

    def check_number(self, key: str, value: Any, *, nonzero: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, found {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, f"{value!r} is not finite")
        if nonzero and v == 0.0:
            raise self.fail(key, "must not be zero")
        return v

    def numbers(self, key: str, n: int, default: tuple[float, ...]) -> tuple[float, ...]:
        if not self.has(key):
            return default
        value = self.obj[key]
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(key, f"expected a list of {n} numbers, found {value!r}")
        return tuple(self.check_number(f"{key}[{i}]", v) for i, v in enumerate(value))

    def string(self, key: str, default: str | None = None) -> str:
        if not self.has(key):
            if default is None:
                raise self.fail(key, "required text missing")
            return default
        value = self.obj[key]
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, f"expected a non-empty text, found {value!r}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        if not self.has(key):
            return default
        value = self.obj[key]
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, found {value!r}")
        return value

    def child(self, key: str, *, required: bool = True) -> Doc | None:
        if not self.has(key):
            if required:
                raise self.fail(key, "required object missing")
            return None
        value = self.obj[key]
        if not isinstance(value, dict):
            raise self.fail(key, f"expected an object, found {type(value).__name__}")
        return Doc(value, self.source, f"{self.key(key)}.")

    def refuse_unknown(self, allowed: Iterable[str]) -> None:
        allowed_set = set(allowed)
        unknown = [k for k in self.obj if k not in allowed_set]
        if unknown:
            raise self.fail(
                unknown[0],
                f"unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed_set))}",
            )

    def check_format(self, expected: str) -> None:
        """``format`` may be absent; an explicit other value is refused."""
        if "format" in self.obj and self.obj["format"] != expected:
            raise self.fail("format", f"expected {expected!r}, found {self.obj['format']!r}")
