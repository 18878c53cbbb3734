"""Exceptions raised by fusion: each names where the problem is and what it is."""

from __future__ import annotations


class FusionError(Exception):
    """Base class of every error fusion raises on purpose."""


class InputFormatError(FusionError):
    """A file or document does not follow its format.

    ``file`` is the file name as the user knows it, ``line`` the 1-based line (text files) or
    ``epoch`` the epoch/scan index, ``field`` the column or key.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        epoch: int | None = None,
        field: str | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.epoch = epoch
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.epoch is not None:
            where.append(f"epoch {self.epoch}")
        if self.field:
            where.append(f"field '{self.field}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message

    def to_dict(self) -> dict[str, object]:
        return {
            "file": self.file,
            "line": self.line,
            "epoch": self.epoch,
            "field": self.field,
            "message": self.message,
        }


class ConfigError(FusionError):
    """A configuration key is unknown or its value is out of range."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")

    def to_dict(self) -> dict[str, object]:
        return {"field": self.key, "message": self.message}


class ProcessingError(FusionError):
    """Input is well formed but cannot be processed (no PPS pulses, no rest phase, ...).

    ``file`` names the file whose content is at fault when one is.
    """

    def __init__(self, message: str, *, file: str | None = None) -> None:
        self.message = message
        self.file = file
        super().__init__(f"{file}: {message}" if file else message)

    def to_dict(self) -> dict[str, object]:
        return {"file": self.file, "message": self.message}
