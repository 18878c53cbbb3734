"""Pydantic request/response models (one per entity: Create / Update / Public / Page)."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, field_validator

from backend.models import JobKind

T = TypeVar("T")


class ErrorDetail(BaseModel):
    file: str | None = None
    line: int | None = None
    epoch: int | None = None
    field: str | None = None
    message: str


class ErrorBody(BaseModel):
    code: str
    message: str
    details: list[ErrorDetail] = Field(default_factory=list)


class ErrorEnvelope(BaseModel):
    error: ErrorBody


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


class Health(BaseModel):
    status: Literal["ok"]
    database: str


class Ready(BaseModel):
    """The server's workers and upload-check processes are warm (``backend.readiness``)."""

    status: Literal["ready", "starting"]
    workers_warm: int
    workers: int
    checks_warm: int
    checks: int


class Info(BaseModel):
    name: str
    version: str
    code_version: str
    mode: str
    job_backend: str
    max_upload_mb: float


class ConfigKeyInfo(BaseModel):
    """One configuration key as the core's parser checks it (fusion.config.config_schema)."""

    key: str = Field(description="dotted key, e.g. 'update.every_s', 'augmented.nhc'")
    type: str = Field(description="number | integer | boolean | choice | multichoice | one_of | "
                      "intervals | vector | json")
    default: Any = None
    description: str
    choices: list[Any] | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool | None = Field(default=None, description="true: the minimum itself "
                                           "is refused")
    length: int | None = Field(default=None, description="the number of components (vector)")


class ConfigDefaults(BaseModel):
    config: dict[str, Any]
    descriptions: dict[str, str]
    keys: list[ConfigKeyInfo] = Field(
        description="every key: type, default, choices or range, description (a submitted "
        "configuration is judged by the core's parser, whose messages the API returns)")


JobStatusLit = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class JobPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    kind: JobKind
    target_id: str
    recording_id: str
    solution_id: str | None
    status: JobStatusLit
    phase: str | None
    progress: float
    error: ErrorBody | None
    attempt: int
    retry_of: str | None
    cancel_requested: bool
    worker_id: str | None
    heartbeat_at: datetime | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class RecordingFilePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    name: str
    sha256: str
    size_bytes: int
    role: str = Field(description="'metadata' (the format's metadata file), the metadata key "
                      "that names the file (a role of GET /formats, e.g. 'imu_file'), or "
                      "'other'")


class RecordingPublic(BaseModel):
    id: str
    name: str
    tags: list[str]
    created_at: datetime
    owner_id: str | None
    status: Literal["pending", "processing", "ready", "failed"]
    bundle_sha256: str
    duration_s: float | None
    start_t_gps_s: float | None
    files: list[RecordingFilePublic]
    series: list[str]
    report: dict[str, Any] | None
    error: ErrorBody | None
    job: JobPublic | None
    n_solutions: int


class RecordingUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, min_length=1, max_length=200)
    tags: list[str] | None = None


# bounds of a filter configuration checked at the API (docs/reliability.md "Limits"); the
# numerical core checks types, signs and the rest
MAX_OUTAGE_INTERVALS = 1000
MIN_UPDATE_INTERVAL_S = 0.01


def check_config_bounds(config: dict[str, Any] | None) -> dict[str, Any] | None:
    """Refuse configurations whose size or schedule no run can use (ValueError naming the
    key): more than MAX_OUTAGE_INTERVALS outages, updates more often than every
    MIN_UPDATE_INTERVAL_S."""
    if not config:
        return config
    outages = config.get("outages_gps_sow")
    if isinstance(outages, list) and len(outages) > MAX_OUTAGE_INTERVALS:
        raise ValueError(f"outages_gps_sow: {len(outages)} intervals, at most "
                         f"{MAX_OUTAGE_INTERVALS} allowed")
    update = config.get("update")
    if isinstance(update, dict):
        for key in ("every_s", "random_sigma_s"):
            v = update.get(key)
            if isinstance(v, int | float) and not isinstance(v, bool) \
                    and 0 < v < MIN_UPDATE_INTERVAL_S:
                raise ValueError(f"update.{key}: {v:g} s, at least {MIN_UPDATE_INTERVAL_S:g} s")
    return config


class SolutionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, max_length=200)
    config: dict[str, Any] | None = None

    @field_validator("config")
    @classmethod
    def _bounded(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        return check_config_bounds(v)


class SolutionBatchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    configs: list[SolutionCreate] = Field(min_length=1, max_length=50)


class SolutionPublic(BaseModel):
    id: str
    recording_id: str
    name: str
    config: dict[str, Any]
    code_version: str
    status: JobStatusLit
    metrics: dict[str, Any] | None
    error: ErrorBody | None
    created_at: datetime
    job: JobPublic | None


class SolutionList(BaseModel):
    items: list[SolutionPublic]


class Series(BaseModel):
    t_gps_s: list[float | None]
    fields: dict[str, list[float | None]]
    n_total: int
    decimated: bool


class SeriesColumns(BaseModel):
    columns: list[str]
    n_rows: int


class SeriesWindowRequest(BaseModel):
    """One window of a solution table, as the GET series routes take it in their query."""
    model_config = ConfigDict(extra="forbid")

    table: Literal["series", "gps", "innovations"]
    fields: list[str] | None = Field(None, min_length=1, max_length=64,
                                     description="column names (all columns without)")
    t0: float | None = Field(None, description="window start, t_gps_s (inclusive)")
    t1: float | None = Field(None, description="window end, t_gps_s (inclusive)")
    max_points: int = Field(2000, ge=2, le=100_000, description="upper bound of returned points")


class SeriesBatchRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    items: list[SeriesWindowRequest] = Field(min_length=1, max_length=64)


class SeriesBatch(BaseModel):
    items: list[Series]


class ComparisonCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    solution_ids: list[str] = Field(min_length=1, max_length=50)
    baseline_id: str | None = None


class ComparisonSolution(BaseModel):
    id: str
    name: str
    recording_id: str
    status: JobStatusLit
    config: dict[str, Any]
    metrics: dict[str, Any] | None


class MetricsRow(BaseModel):
    solution_id: str
    name: str
    values: dict[str, float | None]
    delta_vs_baseline: dict[str, float | None]


class MetricsTable(BaseModel):
    columns: list[str]
    rows: list[MetricsRow]


class ComparisonPublic(BaseModel):
    id: str
    created_at: datetime
    baseline_id: str
    solutions: list[ComparisonSolution]
    config_differences: dict[str, dict[str, Any]]
    metrics: MetricsTable


# --- sweeps and autotuning (backend/api/sweeps.py; fusion.tuning) --------------------------------

class SweepCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, max_length=200)
    sweep: dict[str, Any] = Field(description="sweep document: {base, grid | random, n, seed} "
                                  "(fusion.tuning.space)")


class AutotuneCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, max_length=200)
    base: dict[str, Any] | None = Field(default=None, description="configuration document")
    params: list[str] | None = Field(default=None, min_length=1, max_length=12,
                                     description="dotted keys to tune; default per model")
    bounds: dict[str, tuple[float, float]] | None = Field(
        default=None, description="{key: [lo, hi]} of tuned keys")
    method: Literal["Nelder-Mead", "L-BFGS-B"] = "Nelder-Mead"
    max_evaluations: int = Field(default=120, ge=2, le=2000)


class SweepSolutionsCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rows: list[int] | None = Field(
        default=None, min_length=1, max_length=50,
        description="sweep: row indexes; autotune: 0 = base, 1 = tuned (default [1])")


class SweepPublic(BaseModel):
    id: str
    recording_id: str
    kind: Literal[JobKind.sweep, JobKind.autotune]
    name: str
    spec: dict[str, Any]
    n_runs: int | None
    status: JobStatusLit
    summary: dict[str, Any] | None
    result: dict[str, Any] | None = Field(
        default=None, description="SweepResult / TuneResult when succeeded (GET by id only)")
    code_version: str
    created_at: datetime
    owner_id: str | None
    job: JobPublic | None


# --- recording formats (backend/api/formats.py; fusion.formats) ----------------------------------

class FileRoleInfo(BaseModel):
    key: str = Field(description="the metadata key that names the file (dotted for nested keys)")
    description: str
    required: bool
    extensions: list[str] = Field(description="typical file name endings, e.g. '.pos'")


class MetadataFieldInfo(BaseModel):
    name: str
    type: str = Field(description="number | integer | string | boolean | choice | vector3 | "
                      "list | columns | rotations | number_or_estimate | ... (a form shows "
                      "unknown types as JSON)")
    description: str
    required: bool
    default: Any = None
    choices: list[Any] | None = None
    minimum: float | None = None
    maximum: float | None = None
    unit: str | None = None


class FormatInfo(BaseModel):
    model_config = ConfigDict(extra="allow")

    name: str
    title: str
    description: str
    metadata_file: str = Field(description="the name of the metadata file among files[] "
                               "(its presence selects the format)")
    format: str = Field(description="the metadata's 'format' value")
    upload_field: str = Field(description="form field of POST /recordings that may carry the "
                              "metadata document instead of a file")
    roles: list[FileRoleInfo]
    fields: list[MetadataFieldInfo]


class FormatList(BaseModel):
    items: list[FormatInfo]
