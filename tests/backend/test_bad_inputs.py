"""A corpus of bad recordings and requests, each refused through the real API with a precise 4xx
that names file / line / field, and nothing half-stored (no rows, no blobs, no tmp files).

Most cases are mutations of a short simulated run (fusion.simulate, seeded); a few are built from
the shared sample when it is present. The expected line numbers are computed from the mutated
file itself (the 1-based line that the mutation touched), never copied from an output.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from backend_testutil import stored_files
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend.config import Settings
from backend.db import Database
from backend.models import Job, Recording, RecordingFile

Files = dict[str, bytes]


# --------------------------------------------------------------------------- helpers


def read_folder(folder: Path) -> Files:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def run_doc(files: Files) -> dict:
    return json.loads(files["run.json"])


def set_run(files: Files, **changes: object) -> None:
    doc = run_doc(files)
    doc.update(changes)
    files["run.json"] = json.dumps(doc, indent=2).encode()


def data_line_numbers(text: str, comment: str = "#%") -> list[int]:
    """0-based indices of the data lines (not blank, not a comment) of a text file."""
    return [i for i, ln in enumerate(text.splitlines())
            if ln.strip() and ln.lstrip()[0] not in comment]


def edit_line(files: Files, name: str, k: int, fn: Callable[[str], str],
              comment: str = "#%") -> int:
    """Replace the k-th data line of ``name`` by fn(line); return its 1-based line number."""
    lines = files[name].decode().splitlines()
    idx = data_line_numbers(files[name].decode(), comment)[k]
    lines[idx] = fn(lines[idx])
    files[name] = ("\n".join(lines) + "\n").encode()
    return idx + 1


def set_token(line: str, i: int, value: str) -> str:
    tok = line.split()
    tok[i] = value
    return " ".join(tok)


def daq_matrix(files: Files) -> tuple[list[str], np.ndarray]:
    text = files[run_doc(files)["daq_file"]].decode()
    lines = text.splitlines()
    header = [ln for ln in lines if ln.startswith(("#", "%"))]
    m = np.loadtxt(io.StringIO(text), comments=("#", "%"))
    return header, m


def write_daq(files: Files, header: list[str], m: np.ndarray) -> None:
    body = "\n".join(" ".join(f"{v:.5f}" for v in row) for row in m)
    files[run_doc(files)["daq_file"]] = ("\n".join(header) + "\n" + body + "\n").encode()


def pos_shift_s(text: str, shift_s: int) -> str:
    """Shift every epoch of an RTKLIB .pos (yyyy/mm/dd hh:mm:ss.sss) by whole seconds."""
    from datetime import datetime, timedelta

    out = []
    for ln in text.splitlines():
        if ln.startswith("%") or not ln.strip():
            out.append(ln)
            continue
        tok = ln.split()
        t = datetime.strptime(f"{tok[0]} {tok[1]}", "%Y/%m/%d %H:%M:%S.%f")
        t += timedelta(seconds=shift_s)
        out.append(t.strftime("%Y/%m/%d %H:%M:%S.%f")[:-3] + ln[23:])
    return "\n".join(out) + "\n"


def zip_bytes(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


# --------------------------------------------------------------------------- the corpus


@dataclass
class Expect:
    status: int
    code: str
    file: str | None = None
    line: int | None = None
    field: str | None = None
    contains: str = ""
    epoch: int | None = None


# A case mutates the files of a good run in place (and may return form fields) and returns what
# the API must answer.
Mutation = Callable[[Files], Expect]


def daq_name(f: Files) -> str:
    return str(run_doc(f)["daq_file"])


def cal_name(f: Files) -> str:
    return str(run_doc(f)["calibration_file"])


def pos_name(f: Files, kind: str = "carrier_phase", ant: str = "antenna_1") -> str:
    return str(run_doc(f)["gps_files"][kind][ant])


def c_daq_empty(f: Files) -> Expect:
    f[daq_name(f)] = b""
    return Expect(422, "input_format", daq_name(f), contains="empty")


def c_daq_only_comments(f: Files) -> Expect:
    f[daq_name(f)] = b"# acc_x_V acc_y_V\n% nothing else\n\n"
    return Expect(422, "input_format", daq_name(f), contains="no scans")


def c_daq_truncated_last_line(f: Files) -> Expect:
    name = daq_name(f)
    text = f[name].decode().rstrip("\n")
    cut = text.rsplit(" ", 3)[0]  # the last scan loses its last 3 values
    f[name] = (cut + "\n").encode()
    return Expect(422, "input_format", name, line=cut.count("\n") + 1, contains="7")


def c_daq_wrong_columns(f: Files) -> Expect:
    name = daq_name(f)
    line = edit_line(f, name, 100, lambda ln: ln + " 0.5")
    return Expect(422, "input_format", name, line=line, contains="9")


def c_daq_too_few_columns(f: Files) -> Expect:
    name = daq_name(f)
    line = edit_line(f, name, 7, lambda ln: " ".join(ln.split()[:5]))
    return Expect(422, "input_format", name, line=line, contains="5")


def c_daq_non_numeric(f: Files) -> Expect:
    name = daq_name(f)
    line = edit_line(f, name, 250, lambda ln: set_token(ln, 3, "1,2x"))
    return Expect(422, "input_format", name, line=line)


def c_daq_nan(f: Files) -> Expect:
    name = daq_name(f)
    line = edit_line(f, name, 400, lambda ln: set_token(ln, 0, "nan"))
    return Expect(422, "input_format", name, line=line)


def c_daq_inf(f: Files) -> Expect:
    name = daq_name(f)
    line = edit_line(f, name, 401, lambda ln: set_token(ln, 5, "-inf"))
    return Expect(422, "input_format", name, line=line)


def c_daq_binary_declared_text(f: Files) -> Expect:
    name = daq_name(f)
    f[name] = struct.pack("<800f", *([0.5] * 800))
    return Expect(422, "input_format", name)


def c_daq_text_declared_binary(f: Files) -> Expect:
    set_run(f, daq_encoding="float32")
    # 8 x 4 = 32 bytes per scan: pad the text to a whole number of scans so that only the
    # content (text digits read as floats, or the encoding check) can refuse it
    name = daq_name(f)
    data = f[name]
    f[name] = data + b" " * ((-len(data)) % 32)
    return Expect(422, "input_format", name, field="daq_encoding", contains="text")


def c_daq_utf16_text(f: Files) -> Expect:
    name = daq_name(f)
    f[name] = f[name].decode().encode("utf-16")
    return Expect(422, "input_format", name)


def c_daq_no_pps(f: Files) -> Expect:
    header, m = daq_matrix(f)
    m[:, 7] = 0.0
    write_daq(f, header, m)
    return Expect(422, "processing_error", daq_name(f), contains="PPS")


def c_daq_no_marker(f: Files) -> Expect:
    header, m = daq_matrix(f)
    high = m[:, 7] > 2.5
    # runs of high samples longer than 0.3 s (the marker, 0.5 s) are cut to the PPS width
    start = None
    for i, h in enumerate(np.append(high, False)):
        if h and start is None:
            start = i
        elif not h and start is not None:
            if i - start > 0.3 * 25:
                m[start + 3:i, 7] = 0.0
            start = None
    write_daq(f, header, m)
    return Expect(422, "processing_error", daq_name(f), contains="marker")


def c_daq_stopped_before_marker(f: Files) -> Expect:
    header, m = daq_matrix(f)
    write_daq(f, header, m[: 30 * 25])  # 30 s: the marker (35 s after the start) is not in it
    return Expect(422, "processing_error", daq_name(f), contains="marker")


def c_marker_outside(f: Files) -> Expect:
    from datetime import datetime, timedelta

    t = datetime.fromisoformat(run_doc(f)["marker_utc"].replace("Z", "+00:00"))
    set_run(f, marker_utc=(t + timedelta(hours=3)).isoformat().replace("+00:00", "Z"))
    return Expect(422, "processing_error", pos_name(f), contains="marker_utc")


def c_gps_no_overlap(f: Files) -> Expect:
    for kind in ("carrier_phase", "pseudorange"):
        for ant in ("antenna_1", "antenna_2"):
            n = pos_name(f, kind, ant)
            f[n] = pos_shift_s(f[n].decode(), 7200).encode()
    return Expect(422, "processing_error", pos_name(f), contains="overlap")


def c_pos_no_data(f: Files) -> Expect:
    n = pos_name(f)
    f[n] = b"".join(ln + b"\n" for ln in f[n].splitlines() if ln.startswith(b"%"))
    return Expect(422, "input_format", n, contains="no solution epochs")


def c_pos_empty(f: Files) -> Expect:
    n = pos_name(f)
    f[n] = b""
    return Expect(422, "input_format", n)


def c_pos_unknown_layout(f: Files) -> Expect:
    n = pos_name(f)
    lines = f[n].decode().splitlines()
    hdr = next(i for i, ln in enumerate(lines) if ln.lstrip("% ").startswith("GPST"))
    lines[hdr] = "%  GPST                  foo(x) bar(y) baz(z) Q ns"
    f[n] = ("\n".join(lines) + "\n").encode()
    return Expect(422, "input_format", n, line=hdr + 1, field="columns", contains="layout")


def c_pos_non_monotonic(f: Files) -> Expect:
    n = pos_name(f)
    lines = f[n].decode().splitlines()
    idx = data_line_numbers(f[n].decode(), "%")
    i, j = idx[30], idx[31]
    lines[i], lines[j] = lines[j], lines[i]
    f[n] = ("\n".join(lines) + "\n").encode()
    return Expect(422, "input_format", n, line=j + 1)


def c_pos_duplicated_epoch(f: Files) -> Expect:
    n = pos_name(f)
    lines = f[n].decode().splitlines()
    idx = data_line_numbers(f[n].decode(), "%")
    lines.insert(idx[50] + 1, lines[idx[50]])
    f[n] = ("\n".join(lines) + "\n").encode()
    return Expect(422, "input_format", n, line=idx[50] + 2)


def c_pos_non_numeric(f: Files) -> Expect:
    n = pos_name(f)
    line = edit_line(f, n, 12, lambda ln: ln.replace(ln.split()[2], "48.13x", 1), "%")
    return Expect(422, "input_format", n, line=line)


def c_pos_nan_latitude(f: Files) -> Expect:
    n = pos_name(f)
    line = edit_line(f, n, 13, lambda ln: ln.replace(ln.split()[2], "nan", 1), "%")
    return Expect(422, "input_format", n, line=line)


def c_pos_latitude_123(f: Files) -> Expect:
    n = pos_name(f)
    line = edit_line(f, n, 14, lambda ln: ln.replace(ln.split()[2], "123.000000000", 1), "%")
    return Expect(422, "input_format", n, line=line)


def c_pos_truncated(f: Files) -> Expect:
    n = pos_name(f)
    text = f[n].decode()
    f[n] = text[: len(text) - 60].encode()  # the last line is cut in the middle
    return Expect(422, "input_format", n, line=text[: len(text) - 60].count("\n") + 1)


def c_pos_binary(f: Files) -> Expect:
    n = pos_name(f)
    f[n] = bytes(range(256)) * 40
    return Expect(422, "input_format", n)


def c_cal_missing_k1(f: Files) -> Expect:
    n = cal_name(f)
    doc = json.loads(f[n])
    del doc["accelerometer"]["y"]["k1_V_per_g"]
    f[n] = json.dumps(doc, indent=2).encode()
    return Expect(422, "input_format", n, field="accelerometer.y.k1_V_per_g")


def c_cal_zero_k1(f: Files) -> Expect:
    n = cal_name(f)
    doc = json.loads(f[n])
    doc["gyroscope"]["z"]["k1_V_per_deg_s"] = 0.0
    f[n] = json.dumps(doc, indent=2).encode()
    return Expect(422, "input_format", n, field="gyroscope.z.k1_V_per_deg_s")


def c_cal_not_json(f: Files) -> Expect:
    n = cal_name(f)
    f[n] = f[n][: len(f[n]) // 2]  # truncated JSON
    return Expect(422, "input_format", n)


def c_cal_wrong_format(f: Files) -> Expect:
    n = cal_name(f)
    doc = json.loads(f[n])
    doc["format"] = "imu-calibration/9"
    f[n] = json.dumps(doc).encode()
    return Expect(422, "input_format", n, field="format")


def c_cal_string_value(f: Files) -> Expect:
    n = cal_name(f)
    doc = json.loads(f[n])
    doc["accelerometer"]["x"]["k0_V"] = "0.1 V"
    f[n] = json.dumps(doc).encode()
    return Expect(422, "input_format", n, field="accelerometer.x.k0_V")


def c_run_negative_rate(f: Files) -> Expect:
    set_run(f, sample_rate_hz=-25.0)
    return Expect(422, "input_format", "run.json", field="sample_rate_hz")


def c_run_baseline_zero(f: Files) -> Expect:
    set_run(f, antenna_baseline_m=0.0)
    return Expect(422, "input_format", "run.json", field="antenna_baseline_m")


def c_run_latitude_123(f: Files) -> Expect:
    set_run(f, base_llh=[123.0, 11.5, 567.0])
    return Expect(422, "input_format", "run.json", field="base_llh[0]")


def c_run_base_llh_short(f: Files) -> Expect:
    set_run(f, base_llh=[48.1, 11.5])
    return Expect(422, "input_format", "run.json", field="base_llh")


def c_run_unknown_encoding(f: Files) -> Expect:
    set_run(f, daq_encoding="int16")
    return Expect(422, "input_format", "run.json", field="daq_encoding")


def c_run_bad_marker(f: Files) -> Expect:
    set_run(f, marker_utc="yesterday noon")
    return Expect(422, "input_format", "run.json", field="marker_utc")


def c_run_marker_before_gps_epoch(f: Files) -> Expect:
    set_run(f, marker_utc="1975-01-01T00:00:00Z")
    return Expect(422, "input_format", "run.json", field="marker_utc")


def c_run_no_gps(f: Files) -> Expect:
    set_run(f, gps_files={})
    return Expect(422, "input_format", "run.json", field="gps_files")


def c_run_traversal_name(f: Files) -> Expect:
    set_run(f, calibration_file="../../etc/passwd")
    return Expect(422, "input_format", "run.json", field="calibration_file")


def c_run_names_missing_file(f: Files) -> Expect:
    set_run(f, daq_file="daq_other.txt")
    return Expect(422, "input_format", "run.json", field="daq_file")


def c_run_not_object(f: Files) -> Expect:
    f["run.json"] = b"[1, 2, 3]"
    return Expect(422, "input_format", "run.json", line=1)


def c_run_not_json(f: Files) -> Expect:
    f["run.json"] = b'{\n  "format": "field-run/1",\n  "sample_rate_hz": 25,\n  oops\n}'
    return Expect(422, "input_format", "run.json", line=4)


def c_run_binary(f: Files) -> Expect:
    f["run.json"] = b"\xff\xfe\x00\x01binary\x00"
    return Expect(422, "input_format", "run.json")


def c_run_wrong_format(f: Files) -> Expect:
    set_run(f, format="field-run/7")
    return Expect(422, "input_format", "run.json", field="format")


def c_run_channels_without_timeref(f: Files) -> Expect:
    set_run(f, daq_channels=["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z",
                             "temperature", "spare"])
    return Expect(422, "input_format", "run.json", field="daq_channels")


def c_run_missing(f: Files) -> Expect:
    del f["run.json"]
    return Expect(422, "input_format", "run.json", contains="missing")


TEXT_CASES: dict[str, Mutation] = {
    name[2:]: fn for name, fn in sorted(globals().items())
    if name.startswith("c_") and callable(fn)
}


# binary DAQ (float32) cases: built on a simulated run written in binary
def b_size_not_whole_scans(f: Files) -> Expect:
    n = daq_name(f)
    f[n] = f[n][:-10]
    return Expect(422, "input_format", n, field="daq_encoding", contains="whole number of scans")


def b_empty(f: Files) -> Expect:
    n = daq_name(f)
    f[n] = b""
    return Expect(422, "input_format", n)


def b_nan_scan(f: Files) -> Expect:
    n = daq_name(f)
    a = bytearray(f[n])
    scan = 1234
    a[scan * 32 + 8: scan * 32 + 12] = struct.pack("<f", float("nan"))
    f[n] = bytes(a)
    return Expect(422, "input_format", n, epoch=scan)


def b_declared_float64(f: Files) -> Expect:
    set_run(f, daq_encoding="float64")
    n = daq_name(f)
    size = len(f[n])
    if size % 64 == 0:  # the size alone would fit: pad it so that it does not
        f[n] = f[n] + b"\0" * 32
    return Expect(422, "input_format", n)


def b_text_file_as_binary(f: Files) -> Expect:
    n = daq_name(f)
    f[n] = b"0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8\n" * 1000  # 32 bytes a line: whole scans
    return Expect(422, "input_format", n, field="daq_encoding", contains="text")


BIN_CASES: dict[str, Mutation] = {
    name[2:]: fn for name, fn in sorted(globals().items())
    if name.startswith("b_") and callable(fn)
}


# --------------------------------------------------------------------------- running the corpus


def count_rows(db: Database) -> tuple[int, int, int]:
    with db.session() as s:
        return tuple(s.scalar(select(func.count()).select_from(m)) or 0  # type: ignore[return-value]
                     for m in (Recording, RecordingFile, Job))


def assert_nothing_stored(db: Database, settings: Settings) -> None:
    assert count_rows(db) == (0, 0, 0)
    assert stored_files(settings) == []
    if settings.tmp_dir.exists():
        assert list(settings.tmp_dir.iterdir()) == []


def post_files(client: TestClient, files: Files, data: dict[str, str] | None = None):  # type: ignore[no-untyped-def]
    return client.post("/api/v1/recordings", data=data or {},
                       files=[("files", (n, b)) for n, b in sorted(files.items())])


def check_refusal(r, exp: Expect) -> None:  # type: ignore[no-untyped-def]
    assert r.status_code == exp.status, r.text
    err = r.json()["error"]
    assert err["code"] == exp.code, err
    assert isinstance(err["details"], list)
    if exp.file is not None:
        assert err["details"], err
        d = err["details"][0]
        assert d["file"] == exp.file, err
        assert exp.file in err["message"], err
    if exp.line is not None:
        assert err["details"][0]["line"] == exp.line, err
        assert f"line {exp.line}" in err["message"], err
    if exp.epoch is not None:
        assert err["details"][0]["epoch"] == exp.epoch, err
    if exp.field is not None:
        assert err["details"][0]["field"] == exp.field, err
    if exp.contains:
        assert exp.contains.lower() in err["message"].lower(), err


@pytest.fixture(scope="session")
def sim_files(sim_dir: Path) -> Files:
    files = read_folder(sim_dir)
    assert run_doc(files)["daq_encoding"] == "text"
    return files


@pytest.fixture(scope="session")
def sim_bin_files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    from fusion.simulate import SimParams, simulate_run

    out = tmp_path_factory.mktemp("simbin") / "sim-run-bin"
    simulate_run(out, SimParams(seed=12, duration_s=300.0, rest0_s=150.0, rest1_s=20.0,
                                encoding="float32"))
    files = read_folder(out)
    files.pop("truth.csv", None)
    return files


def test_good_simulated_run_is_accepted(client: TestClient, sim_files: Files) -> None:
    """The corpus' base is a good run: without the mutation it is stored (201)."""
    r = post_files(client, sim_files)
    assert r.status_code == 201, r.text


@pytest.mark.parametrize("case", sorted(TEXT_CASES), ids=sorted(TEXT_CASES))
def test_bad_recording_refused(case: str, client: TestClient, settings: Settings, db: Database,
                               sim_files: Files) -> None:
    files = dict(sim_files)
    exp = TEXT_CASES[case](files)
    r = post_files(client, files)
    check_refusal(r, exp)
    assert_nothing_stored(db, settings)


@pytest.mark.parametrize("case", sorted(BIN_CASES), ids=sorted(BIN_CASES))
def test_bad_binary_recording_refused(case: str, client: TestClient, settings: Settings,
                                      db: Database, sim_bin_files: Files) -> None:
    files = dict(sim_bin_files)
    exp = BIN_CASES[case](files)
    r = post_files(client, files)
    check_refusal(r, exp)
    assert_nothing_stored(db, settings)


def test_a_run_that_starts_moving_is_accepted_and_says_so(client: TestClient, db: Database,
                                                         settings: Settings,
                                                         sim_files: Files) -> None:
    """No rest phase is not an error: the IMU channels of the first 140 s are those of the
    drive (the vehicle moves at once); the run is stored and its report says why no rest phase
    was found instead of inventing one."""
    files = dict(sim_files)
    header, m = daq_matrix(files)
    n, src = int(140 * 25), int(150 * 25)
    m[:n, :6] = m[src:src + n, :6]
    write_daq(files, header, m)
    r = post_files(client, files)
    assert r.status_code == 201, r.text
    rec = r.json()
    if rec["status"] != "ready":
        from backend.jobs.tasks import execute

        assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    rec = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert rec["status"] == "ready", rec["error"]
    rest = rec["report"]["calibration"]["rest"]
    assert rest["found"] is False or rest["duration_s"] < 140.0, rest
    assert rest.get("reason") or rest["found"], rest


def test_good_binary_run_is_accepted(client: TestClient, sim_bin_files: Files) -> None:
    r = post_files(client, sim_bin_files)
    assert r.status_code == 201, r.text


# --------------------------------------------------------------------------- requests


def _zip_traversal() -> bytes:
    return zip_bytes({"../../evil.txt": b"x", "run/run.json": b"{}"})


REQUEST_CASES: dict[str, tuple[Callable[[Files], tuple[list, dict[str, str]]], Expect]] = {
    # (files, form fields) from the good run -> expected refusal
    "zip_by_name": (lambda f: ([("files", ("run.zip", zip_bytes(f)))], {}),
                    Expect(415, "unsupported_media_type", "run.zip", contains="archive")),
    "zip_by_content": (lambda f: ([("files", ("run.dat", zip_bytes(f)))], {}),
                       Expect(415, "unsupported_media_type", "run.dat", contains="archive")),
    "zip_path_traversal": (lambda f: ([("files", ("x.zip", _zip_traversal()))], {}),
                           Expect(415, "unsupported_media_type", "x.zip")),
    "tar_gz": (lambda f: ([("files", ("run.tar.gz", b"\x1f\x8b\x08\x00" + b"\0" * 64))], {}),
               Expect(415, "unsupported_media_type", "run.tar.gz")),
    "name_too_long": (lambda f: (_parts(f), {"name": "n" * 201}),
                      Expect(422, "validation_error", field="name", contains="200")),
    "too_many_tags": (lambda f: (_parts(f), {"tags": ",".join(f"t{i}" for i in range(33))}),
                      Expect(422, "validation_error", field="tags", contains="32")),
    "tag_too_long": (lambda f: (_parts(f), {"tags": "ok," + "x" * 65}),
                     Expect(422, "validation_error", field="tags[1]", contains="64")),
    "tags_not_a_list": (lambda f: (_parts(f), {"tags": '["a", 3]'}),
                        Expect(422, "validation_error", field="tags")),
    "too_many_files": (lambda f: (_parts(f) + [("files", (f"extra{i}.txt", b"x"))
                                               for i in range(60)], {}),
                       Expect(413, "payload_too_large", contains="64 files")),
    "duplicate_file": (lambda f: (_parts(f) + [("files", ("sub/daq.txt", b"1"))], {}),
                       Expect(422, "input_format", "daq.txt", contains="duplicate")),
    "dot_dot_name": (lambda f: (_parts(f) + [("files", ("..", b"1"))], {}),
                     Expect(422, "input_format", "..", contains="invalid file name")),
    "directory_name": (lambda f: (_parts(f) + [("files", ("some/dir/", b"1"))], {}),
                       Expect(422, "input_format", "some/dir/", contains="invalid file name")),
    "no_files": (lambda f: ([], {"name": "x"}),
                 Expect(422, "input_format", "run.json", contains="missing")),
    "run_json_field_invalid": (lambda f: ([p for p in _parts(f) if p[1][0] != "run.json"],
                                          {"run_json": "{\n\n  nope"}),
                               Expect(422, "input_format", "run.json", line=3)),
}


def _parts(f: Files) -> list:
    return [("files", (n, b)) for n, b in sorted(f.items())]


@pytest.mark.parametrize("case", sorted(REQUEST_CASES), ids=sorted(REQUEST_CASES))
def test_bad_upload_request_refused(case: str, client: TestClient, settings: Settings,
                                    db: Database, sim_files: Files) -> None:
    make, exp = REQUEST_CASES[case]
    files, data = make(dict(sim_files))
    if files:
        r = client.post("/api/v1/recordings", files=files, data=data)
    else:  # a multipart body with fields only
        r = client.post("/api/v1/recordings", files={"name": (None, data["name"])})
    check_refusal(r, exp)
    assert_nothing_stored(db, settings)


def test_path_in_client_name_never_reaches_the_store(client: TestClient, settings: Settings,
                                                     sim_files: Files) -> None:
    """Stored names are sha256 digests; a client path only keeps its base name in the row."""
    files = [("files", (f"../../../{n}", b)) for n, b in sorted(sim_files.items())]
    r = client.post("/api/v1/recordings", files=files)
    assert r.status_code == 201, r.text
    assert sorted(x["name"] for x in r.json()["files"]) == sorted(sim_files)
    stored = [p.name for p in stored_files(settings) if "blobs" in p.parts]
    assert len(stored) == len(sim_files)
    assert all(len(n) == 64 and set(n) <= set("0123456789abcdef") for n in stored)
    assert not (settings.DATA_DIR.parent / "run.json").exists()


def test_wrong_content_type_refused(client: TestClient, settings: Settings,
                                    db: Database) -> None:
    r = client.post("/api/v1/recordings", json={"files": []})
    check_refusal(r, Expect(415, "unsupported_media_type", contains="multipart"))
    r = client.post("/api/v1/recordings", content=b"--x\r\nbroken",
                    headers={"Content-Type": "multipart/form-data; boundary=zz"})
    assert r.status_code in (400, 422), r.text
    assert_nothing_stored(db, settings)


# --------------------------------------------------------------------------- configurations

CONFIG_CASES: dict[str, tuple[dict, str]] = {
    # config -> the field the 422 must name
    "unknown_top_key": ({"modle": "paper_lkf"}, "config.modle"),
    "unknown_model": ({"model": "magic"}, "config.model"),
    "unknown_noise_key": ({"noise": {"q_pos": 1.0}}, "config.noise.q_pos"),
    "negative_noise": ({"noise": {"q_position_m": -1.0}}, "config.noise.q_position_m"),
    "zero_update_interval": ({"update": {"every_s": 0}}, "config.update.every_s"),
    "negative_update_interval": ({"update": {"every_s": -3}}, "config.update.every_s"),
    "nan_as_string": ({"noise": {"r_position_m": "NaN"}}, "config.noise.r_position_m"),
    "unknown_gps_solution": ({"gps_solution": "rtk"}, "config.gps_solution"),
    "unknown_observation": ({"observations": ["altitude"]}, "config.observations"),
    "observations_not_list": ({"observations": "position"}, "config.observations"),
    "bad_loop": ({"loop": "half"}, "config.loop"),
    "smoother_not_bool": ({"smoother": "yes"}, "config.smoother"),
    "outage_reversed": ({"outages_gps_sow": [[383700, 383600]]}, "config.outages_gps_sow"),
}


@pytest.fixture
def stored_recording(client: TestClient, sim_files: Files) -> str:
    r = post_files(client, sim_files)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _solution_rows(db: Database) -> int:
    from backend.models import Solution

    with db.session() as s:
        return s.scalar(select(func.count()).select_from(Solution)) or 0


@pytest.mark.parametrize("case", sorted(CONFIG_CASES), ids=sorted(CONFIG_CASES))
def test_bad_configuration_refused(case: str, client: TestClient, db: Database,
                                   stored_recording: str) -> None:
    config, field = CONFIG_CASES[case]
    r = client.post(f"/api/v1/recordings/{stored_recording}/solutions",
                    json={"name": case, "config": config})
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["code"] == "config_error", err
    assert err["details"][0]["field"].startswith(field), err
    # the batch route names the item
    r = client.post(f"/api/v1/recordings/{stored_recording}/solutions:batch",
                    json={"configs": [{"config": {}}, {"config": config}]})
    assert r.status_code == 422, r.text
    assert r.json()["error"]["details"][0]["field"].startswith(
        field.replace("config.", "configs[1].")), r.text
    assert _solution_rows(db) == 0
