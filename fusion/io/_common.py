"""Shared helpers of the readers: file access, text decoding, strict numeric tables.

Every text table is parsed twice at most: a fast C parse (numpy or pandas), and, only when
the fast pass fails or yields a non-finite value, a line-by-line scan whose sole purpose is to
name the first bad line and column. The line scan is the authority: a number is what
``NUMBER_RE`` matches (no 'nan', 'inf', '1_000', hex or quoted values).
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError

PathLike = str | os.PathLike[str]

_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
NUMBER_RE = re.compile(_NUM)
_TO_BLANK = str.maketrans({",": " ", ";": " ", "\t": " "})


def display(path: PathLike, display_name: str | None) -> str:
    """The name errors use: the user's name for the file, else the path as given."""
    return display_name if display_name is not None else os.fspath(path)


def read_bytes(path: PathLike, name: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise InputFormatError("file not found", file=name) from None
    except IsADirectoryError:
        raise InputFormatError("is a directory, not a file", file=name) from None
    except OSError as exc:
        raise InputFormatError(f"cannot be read: {exc.strerror}", file=name) from None


def line_of_offset(raw: bytes, offset: int) -> int:
    """1-based line holding byte ``offset``."""
    return raw.count(b"\n", 0, offset) + 1


def decode_text(raw: bytes, name: str) -> str:
    """Bytes of a text file -> str with '\\n' line ends; binary content is refused by line."""
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise InputFormatError(
            f"binary data (NUL byte at offset {nul}) in a text file; "
            "is it a binary file (daq_encoding float32/float64)?",
            file=name,
            line=line_of_offset(raw, nul),
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFormatError(
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
            "binary data in a text file?",
            file=name,
            line=line_of_offset(raw, exc.start),
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def blank_comments(text: str) -> str:
    """Blank every comment ('#' or '%' to the end of its line), keeping the line count.

    Cost grows with the number of comment characters, not the size of the text: files carry
    a few header comments, and the data between them is copied in a handful of slices.
    """
    pieces: list[str] = []
    pos = 0
    n = len(text)
    while pos < n:
        k_hash = text.find("#", pos)
        k_pct = text.find("%", pos)
        ks = [k for k in (k_hash, k_pct) if k >= 0]
        if not ks:
            break
        k = min(ks)
        end = text.find("\n", k)
        end = n if end < 0 else end
        pieces.append(text[pos:k])
        pos = end
    pieces.append(text[pos:])
    return "".join(pieces)


#: tables up to this many characters are parsed by numpy, larger ones by pandas (see _fast_table)
NUMPY_TABLE_MAX_CHARS = 2_000_000


def _fast_table(text: str, sep: str) -> npt.NDArray[np.float64] | None:
    """C parse of a comment-free text (``sep``: one character, or r"\\s+" for runs of blanks);
    None when anything is off (a bad token, a ragged row, a non-finite value).

    Up to ``NUMPY_TABLE_MAX_CHARS`` numpy's ``loadtxt``, above it pandas' reader: importing
    pandas costs about 0.6 s (most of it for a 12-minute recording's CLI run), its parser is
    about 3x faster per line (0.05 s against 0.16 s for 90,000 lines of 8 values). Both give
    the same values (every token correctly rounded) and fail on the same input.
    """
    if not text.strip():
        return None
    if len(text) > NUMPY_TABLE_MAX_CHARS:
        return _pandas_table(text, sep)
    delimiter = None if sep == r"\s+" else sep
    try:
        values = np.loadtxt(
            io.StringIO(text), dtype=np.float64, delimiter=delimiter, comments=None, ndmin=2,
            quotechar=None,
        )
    except ValueError:
        return None
    if values.size == 0 or not np.isfinite(values).all():
        return None
    return values


def _pandas_table(text: str, sep: str) -> npt.NDArray[np.float64] | None:
    import pandas as pd  # here, not at import: ``import fusion`` does not load pandas

    try:
        frame = pd.read_csv(
            io.StringIO(text),
            sep=sep,
            header=None,
            dtype=np.float64,
            quoting=csv.QUOTE_NONE,
            engine="c",
            skip_blank_lines=True,
            na_filter=True,
        )
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    values = frame.to_numpy(dtype=np.float64)
    if values.ndim != 2 or not np.isfinite(values).all():
        return None
    return values


def parse_number(token: str) -> float | None:
    """Strict number: a finite float, or None."""
    if NUMBER_RE.fullmatch(token) is None:
        return None
    value = float(token)
    return value if np.isfinite(value) else None


def _diagnose(
    tokens: list[str], field_names: Sequence[str], *, name: str, lineno: int, what: str
) -> None:
    """Raise the precise error of one bad line (wrong count or a bad token)."""
    ncols = len(field_names)
    if len(tokens) != ncols:
        missing = field_names[len(tokens)] if len(tokens) < ncols else f"column {ncols + 1}"
        raise InputFormatError(
            f"expected {ncols} {what} ({', '.join(field_names)}), found {len(tokens)}",
            file=name,
            line=lineno,
            field=missing,
        )
    for k, token in enumerate(tokens):
        if parse_number(token) is None:
            if token == "":
                kind = "empty"
            elif token.lower().lstrip("+-") in _NONFINITE:
                kind = "not finite"
            else:
                kind = "not a number"
            raise InputFormatError(
                f"column {k + 1} ({field_names[k]}): {token!r} is {kind}",
                file=name,
                line=lineno,
                field=field_names[k],
            )


_NONFINITE = {"nan", "inf", "infinity", "snan", "qnan"}


def scan_table(
    text: str,
    *,
    name: str,
    field_names: Sequence[str],
    splitter: str | None = None,
    what: str = "values",
    first_line: int = 1,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Line-by-line strict parse. Returns (values (n, k), 1-based line numbers).

    ``splitter`` None: blanks, tabs, commas, semicolons (mixed); else a one-character
    delimiter, blanks around fields allowed, empty fields refused. ``text`` must be
    comment-free (``blank_comments``) with '\\n' line ends; ``first_line`` is the number of
    its first line in the file. Blank lines are skipped.
    """
    ncols = len(field_names)
    if splitter is None:
        text = text.translate(_TO_BLANK)
        sep = " +"
    else:
        sep = r"[ \t]*" + re.escape(splitter) + r"[ \t]*"
    line_re = re.compile(r"[ \t]*" + _NUM + f"(?:{sep}{_NUM}){{{ncols - 1}}}" + r"[ \t]*")
    good: list[str] = []
    lines: list[int] = []
    for i, line in enumerate(text.split("\n")):
        if line_re.fullmatch(line) is not None:
            good.append(line)
            lines.append(first_line + i)
            continue
        if not line.strip():
            continue
        tokens = line.split() if splitter is None else [t.strip() for t in line.split(splitter)]
        _diagnose(tokens, field_names, name=name, lineno=first_line + i, what=what)
        raise InputFormatError(  # pragma: no cover - _diagnose raises for every bad line
            "cannot parse line", file=name, line=first_line + i
        )
    joined = " ".join(good)
    if splitter is not None:
        joined = joined.replace(splitter, " ")
    values = np.array(joined.split(), dtype=np.float64).reshape(len(good), ncols)
    bad = ~np.isfinite(values)
    if bad.any():  # e.g. 1e999 overflows to inf
        i, k = (int(v) for v in np.argwhere(bad)[0])
        raise InputFormatError(
            f"column {k + 1} ({field_names[k]}): value overflows to {values[i, k]}",
            file=name,
            line=int(lines[i]),
            field=field_names[k],
        )
    return values, np.array(lines, dtype=np.int64)


def parse_table(
    text: str,
    *,
    name: str,
    field_names: Sequence[str],
    what: str = "values",
    first_line: int = 1,
) -> npt.NDArray[np.float64]:
    """A numeric table separated by blanks, tabs, commas or semicolons (mixed allowed).

    '#' and '%' start comments. Fast numpy pass; on any trouble the strict line scan names
    the first bad line and column.
    """
    body = blank_comments(text) if ("#" in text or "%" in text) else text
    fast = _fast_table(body.translate(_TO_BLANK), r"\s+") if body.strip() else None
    if fast is not None and fast.shape[1] == len(field_names):
        return fast
    values, _ = scan_table(
        body, name=name, field_names=field_names, what=what, first_line=first_line
    )
    return values


def parse_table_lines(
    text: str,
    *,
    name: str,
    field_names: Sequence[str],
    what: str = "values",
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """``parse_table`` that also returns the 1-based line of each row.

    Comments must be blanked already (their lines kept, empty). Refuses an empty table.
    """
    lines = np.array([i + 1 for i, s in enumerate(text.split("\n")) if s.strip()], dtype=np.int64)
    if lines.size == 0:
        raise InputFormatError("no data lines", file=name)
    fast = _fast_table(text.translate(_TO_BLANK), r"\s+")
    if fast is not None and fast.shape == (lines.size, len(field_names)):
        return fast, lines
    return scan_table(text, name=name, field_names=field_names, what=what)
