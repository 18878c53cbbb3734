"""The registry of recording formats: what each declares, and the lookup by folder contents.

A format entry declares its metadata file (``run.json``, ``imulog.json``, ...), the roles of
the files that metadata names (required or optional, typical extensions), the schema of its
other keys (type, default, range or choices, description), how to read a folder into its
recording object and how to preprocess that object into the one ``fusion.results.Preprocessed``.

``fusion.formats.load_recording``, the service's upload check and ``GET /api/v1/formats`` all
read this registry, so a new format is one module under ``fusion/formats/`` that calls
``register``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fusion.errors import InputFormatError
from fusion.results import Preprocessed

Progress = Callable[[str, float], None]

__all__ = ["FileRole", "FormatEntry", "MetadataField", "FORMATS", "register", "detect",
           "entry_for", "by_metadata_file"]


@dataclass(frozen=True)
class FileRole:
    """A file the metadata names, by the metadata key that names it."""

    key: str  # e.g. "imu_file", or "gps_files.carrier_phase.antenna_1"
    description: str
    required: bool = True
    extensions: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "description": self.description, "required": self.required,
                "extensions": list(self.extensions)}


@dataclass(frozen=True)
class MetadataField:
    """One key of the metadata file besides the file names (the upload form shows it)."""

    name: str
    type: str  # "number" | "integer" | "string" | "boolean" | "choice" | "vector3" | "object" ...
    description: str
    default: Any = None
    required: bool = False
    choices: tuple[Any, ...] = ()
    minimum: float | None = None
    maximum: float | None = None
    unit: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "type": self.type,
                             "description": self.description, "required": self.required,
                             "default": self.default}
        if self.choices:
            d["choices"] = list(self.choices)
        if self.minimum is not None:
            d["minimum"] = self.minimum
        if self.maximum is not None:
            d["maximum"] = self.maximum
        if self.unit is not None:
            d["unit"] = self.unit
        return d


@dataclass(frozen=True)
class FormatEntry:
    """A recording format: metadata file, file roles, schema, reader and preprocessing."""

    name: str  # stable id, e.g. "daq-run"
    title: str
    description: str
    metadata_file: str
    format_tag: str  # the metadata's "format" value, e.g. "field-run/1"
    roles: tuple[FileRole, ...]
    fields: tuple[MetadataField, ...]
    load: Callable[[Path, dict[str, str]], Any]
    preprocess: Callable[[Any, Progress | None], Preprocessed]
    recording_type: type
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "description": self.description,
                "metadata_file": self.metadata_file, "format": self.format_tag,
                "roles": [r.to_dict() for r in self.roles],
                "fields": [f.to_dict() for f in self.fields], **dict(self.extra)}


FORMATS: dict[str, FormatEntry] = {}


def register(entry: FormatEntry) -> FormatEntry:
    """Add a format to the registry (by its name; a metadata file name belongs to one format)."""
    for other in FORMATS.values():
        if other.name != entry.name and other.metadata_file == entry.metadata_file:
            raise ValueError(f"metadata file {entry.metadata_file!r} already belongs to "
                             f"format {other.name!r}")
    FORMATS[entry.name] = entry
    return entry


def by_metadata_file(name: str) -> FormatEntry | None:
    for e in FORMATS.values():
        if e.metadata_file == name:
            return e
    return None


def detect(folder: Path | str) -> FormatEntry:
    """The format of a recording folder: the one whose metadata file it holds."""
    folder = Path(folder)
    found = [e for e in FORMATS.values() if (folder / e.metadata_file).is_file()]
    if len(found) > 1:
        names = " and ".join(e.metadata_file for e in found)
        raise InputFormatError(f"a recording has one metadata file, this folder has {names}",
                               file=found[1].metadata_file)
    if not found:
        wanted = ", ".join(f"{e.metadata_file} ({e.title})" for e in FORMATS.values())
        first = next(iter(FORMATS.values()))
        raise InputFormatError(f"{first.metadata_file} is missing: a recording needs its "
                               f"metadata file, one of {wanted}", file=first.metadata_file)
    return found[0]


def entry_for(recording: Any) -> FormatEntry:
    """The format a recording object (what ``load`` returned) belongs to."""
    for e in FORMATS.values():
        if isinstance(recording, e.recording_type):
            return e
    raise TypeError(f"not a recording of a registered format: {type(recording).__name__}")
