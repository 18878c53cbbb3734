"""The NMEA 0183 reader (fusion.io.nmea): known sentences, checksums, quality, time, sd."""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from fusion.errors import InputFormatError
from fusion.io import read_nmea
from fusion.io.nmea import KNOT_M_S, NmeaLog, nmea_checksum
from fusion.timing.timebase import utc_to_t_gps_s

Raises = Callable[..., InputFormatError]

# the textbook pair of sentences (12:35:19 UTC on 23 March 1994, Munich)
GGA_TEXTBOOK = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
RMC_TEXTBOOK = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"


def _s(body: str) -> str:
    return f"${body}*{nmea_checksum(body)}"


def gga(hms: str, quality: int = 4, *, talker: str = "GP", pos: str = "4807.0380,N,01131.0000,E",
        hdop: str = "0.9", sep: str = "46.9") -> str:
    return _s(f"{talker}GGA,{hms},{pos},{quality},08,{hdop},545.4,M,{sep},M,,")


def rmc(hms: str, date: str = "230394", *, speed: str = "0.00", course: str = "",
        status: str = "A", talker: str = "GP") -> str:
    return _s(f"{talker}RMC,{hms},{status},4807.0380,N,01131.0000,E,{speed},{course},{date},,,D")


def _write(tmp_path: Path, lines: list[str], name: str = "gnss.nmea") -> Path:
    p = tmp_path / name
    p.write_text("\r\n".join(lines) + "\r\n", encoding="ascii")
    return p


def _read(tmp_path: Path, lines: list[str]) -> NmeaLog:
    return read_nmea(_write(tmp_path, lines), display_name="gnss.nmea")


def _epochs(n: int, start_s: int = 0, **kw: str) -> list[str]:
    """RMC + GGA of n epochs at 1 Hz from 12:00:00 + start_s."""
    out = []
    for k in range(start_s, start_s + n):
        hms = f"12{k // 60:02d}{k % 60:02d}.00"
        out += [rmc(hms, **kw), gga(hms)]
    return out


# --------------------------------------------------------------------------- known values


def test_checksum_of_the_textbook_sentences() -> None:
    for s in (GGA_TEXTBOOK, RMC_TEXTBOOK):
        assert nmea_checksum(s[1:s.index("*")]) == s[-2:]


def test_textbook_sentences_give_their_values(tmp_path: Path) -> None:
    log = _read(tmp_path, [RMC_TEXTBOOK, GGA_TEXTBOOK])
    sol = log.solution
    assert sol.n_epochs == 1 and sol.layout == "llh" and sol.time_system == "UTC"
    assert sol.lat_deg[0] == pytest.approx(48 + 7.038 / 60, abs=1e-12)
    assert sol.lon_deg[0] == pytest.approx(11 + 31.0 / 60, abs=1e-12)
    assert sol.h_m[0] == pytest.approx(545.4 + 46.9)  # altitude + geoid separation
    assert sol.q[0] == 5 and sol.ns[0] == 8  # GGA quality 1 (SPS) -> single
    # 1994: GPS - UTC = 9 s
    assert sol.t_gps_s[0] == utc_to_t_gps_s(datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC))
    assert sol.t_gps_s[0] == (datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC)
                              - datetime(1980, 1, 6, tzinfo=UTC)).total_seconds() + 9
    speed = 22.4 * 1852 / 3600
    assert sol.v_n_m_s is not None and sol.v_e_m_s is not None and sol.v_u_m_s is None
    assert sol.v_n_m_s[0] == pytest.approx(speed * math.cos(math.radians(84.4)))
    assert sol.v_e_m_s[0] == pytest.approx(speed * math.sin(math.radians(84.4)))
    # no GST: sd from HDOP 0.9 x UERE 3 m of a single fix
    assert sol.sd_n_m[0] == pytest.approx(0.9 * 3.0 / math.sqrt(2))
    assert sol.sd_e_m[0] == sol.sd_n_m[0]
    assert sol.sd_u_m[0] == pytest.approx(1.5 * 0.9 * 3.0)
    assert not log.sd_from_gst[0] and any("HDOP" in n for n in log.notes)
    assert sol.line is not None and sol.line[0] == 2  # the GGA's line
    with pytest.raises(ValueError):
        sol.lat_deg[0] = 0.0  # read-only, as read_pos's


def test_hemispheres_sign_the_angles(tmp_path: Path) -> None:
    lines = [rmc("000000"), gga("000000", pos="3352.1280,S,15112.5580,W")]
    sol = _read(tmp_path, lines).solution
    assert sol.lat_deg[0] == pytest.approx(-(33 + 52.128 / 60))
    assert sol.lon_deg[0] == pytest.approx(-(151 + 12.558 / 60))


# --------------------------------------------------------------------------- quality


@pytest.mark.parametrize(("quality", "q"), [(4, 1), (5, 2), (2, 4), (1, 5), (3, 5)])
def test_fix_quality_maps_to_rtklib_q(tmp_path: Path, quality: int, q: int) -> None:
    sol = _read(tmp_path, [rmc("120000.00"), gga("120000.00", quality)]).solution
    assert int(sol.q[0]) == q


def test_epochs_without_a_fix_are_dropped_and_counted(tmp_path: Path) -> None:
    lines = _epochs(3)
    lines += [rmc("120003.00"), _s("GPGGA,120003.00,,,,,0,00,99.9,,,,,,")]
    lines += [rmc("120004.00"), gga("120004.00", 6)]
    lines += [rmc("120005.00")]  # no GGA at all
    lines += _epochs(1, 6)
    log = _read(tmp_path, lines)
    assert log.solution.n_epochs == 4
    assert log.counts["epochs_quality_0"] == 1 and log.counts["epochs_quality_6"] == 1
    assert log.counts["epochs_without_gga"] == 1
    notes = " ".join(log.notes)
    assert "quality 0 (invalid), first at line 8" in notes
    assert "quality 6 (dead reckoning), first at line 10" in notes
    assert "without a GGA sentence, first at line 11" in notes
    np.testing.assert_allclose(np.diff(log.solution.t_gps_s), [1.0, 1.0, 4.0])


def test_no_fix_at_all_is_an_error(tmp_path: Path, raises_at: Raises) -> None:
    p = _write(tmp_path, [rmc("120000.00"), gga("120000.00", 0)])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", field="GGA quality",
              match="no GGA sentence with a GNSS fix")


# --------------------------------------------------------------------------- time


def test_leap_second_and_midnight(tmp_path: Path) -> None:
    """2016-12-31 23:59:60 is a leap second (GPS - UTC 17 -> 18 s); GGA-only epochs after
    midnight take the next day."""
    lines = [rmc("235959.00", "311216"), gga("235959.00"), gga("235960.00"),
             gga("000000.00"), gga("000001.00")]
    t = _read(tmp_path, lines).solution.t_gps_s
    np.testing.assert_array_equal(np.diff(t), [1.0, 1.0, 1.0])
    assert t[2] == utc_to_t_gps_s(datetime(2017, 1, 1, tzinfo=UTC))
    assert t[2] - (datetime(2017, 1, 1, tzinfo=UTC)
                   - datetime(1980, 1, 6, tzinfo=UTC)).total_seconds() == 18
    assert t[0] == utc_to_t_gps_s(datetime(2016, 12, 31, 23, 59, 59, tzinfo=UTC))


def test_epochs_before_the_first_date_take_it(tmp_path: Path) -> None:
    lines = [gga("235959.50"), rmc("000000.50", "010125"), gga("000000.50")]
    t = _read(tmp_path, lines).solution.t_gps_s
    assert t[1] == utc_to_t_gps_s(datetime(2025, 1, 1, 0, 0, 0, 500000, tzinfo=UTC))
    assert t[1] - t[0] == pytest.approx(1.0)


def test_zda_gives_the_date(tmp_path: Path) -> None:
    lines = [_s("GNZDA,101500.00,08,07,2025,00,00"), gga("101500.00", talker="GN")]
    t = _read(tmp_path, lines).solution.t_gps_s
    assert t[0] == utc_to_t_gps_s(datetime(2025, 7, 8, 10, 15, tzinfo=UTC))


def test_leap_second_on_an_ordinary_day_is_refused(tmp_path: Path, raises_at: Raises) -> None:
    p = _write(tmp_path, [rmc("235959.00", "300625"), gga("235959.00"), gga("235960.00")])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=3, field="time",
              match="without a leap second")


def test_no_date_is_an_error(tmp_path: Path, raises_at: Raises) -> None:
    p = _write(tmp_path, [gga("120000.00"), gga("120001.00")])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", field="RMC date",
              match="no RMC or ZDA")


def test_time_going_backwards_names_the_line(tmp_path: Path, raises_at: Raises) -> None:
    lines = _epochs(3) + [rmc("120001.50"), gga("120001.50")]
    p = _write(tmp_path, lines)
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=7, field="time",
              match="goes back 0.500 s from the epoch of line 5")
    # the same time again, later in the log
    p = _write(tmp_path, _epochs(3) + [gga("120001.00")])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=7, field="time",
              match="goes back 1.000 s from the epoch of line 5")


def test_a_date_going_back_names_its_line(tmp_path: Path, raises_at: Raises) -> None:
    lines = [rmc("120000.00", "230394"), gga("120000.00"), rmc("120001.00", "220394")]
    p = _write(tmp_path, lines)
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=3, field="date",
              match="goes back")


# --------------------------------------------------------------------------- sd


def test_gst_sigmas_are_the_sd(tmp_path: Path) -> None:
    lines = [rmc("120000.00"), gga("120000.00"), _s("GPGST,120000.00,0.8,0.02,0.01,35,"
                                                    "0.013,0.011,0.031"),
             rmc("120001.00"), gga("120001.00"), _s("GPGST,120001.00,0.8,,,,,,"),
             rmc("120002.00"), gga("120002.00"), _s("GPGST,120002.00,0.8,0.02,0.01,35,"
                                                    "0.012,0.014,")]
    log = _read(tmp_path, lines)
    sol = log.solution
    assert (sol.sd_n_m[0], sol.sd_e_m[0], sol.sd_u_m[0]) == (0.013, 0.011, 0.031)
    # empty sigmas: from HDOP 0.9 x UERE 0.02 m of an RTK fix
    assert sol.sd_n_m[1] == pytest.approx(0.9 * 0.02 / math.sqrt(2))
    assert sol.sd_u_m[2] == pytest.approx(1.5 * 0.014)  # no altitude sigma: 1.5 x horizontal
    np.testing.assert_array_equal(log.sd_from_gst, [True, False, True])


def test_negative_sigma_is_refused(tmp_path: Path, raises_at: Raises) -> None:
    p = _write(tmp_path, [rmc("120000.00"), gga("120000.00"),
                          _s("GPGST,120000.00,0.8,0.02,0.01,35,-0.013,0.011,0.031")])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=3,
              field="GST latitude sigma")


# --------------------------------------------------------------------------- checksums


def test_an_isolated_corrupt_line_is_skipped_and_named(tmp_path: Path) -> None:
    lines = _epochs(200, speed="10.0", course="90.0")
    lines[101] = lines[101][:-2] + ("00" if lines[101][-2:] != "00" else "11")  # a GGA
    lines[150] = lines[150][:30]  # an RMC cut short: no checksum
    log = _read(tmp_path, lines)
    assert log.skipped[0][0] == 102 and "does not match" in log.skipped[0][1]
    assert log.skipped[1][0] == 151 and "no checksum" in log.skipped[1][1]
    assert log.solution.n_epochs == 199  # the epoch of the corrupt GGA is dropped
    assert log.counts["corrupt_lines_skipped"] == 2
    assert any("line 102" in n and "line 151" in n for n in log.notes)
    assert any("interpolated" in n for n in log.notes)  # the epoch whose RMC was cut
    assert log.solution.v_e_m_s is not None
    np.testing.assert_allclose(log.solution.v_e_m_s, 10.0 * KNOT_M_S)


def test_strict_refuses_the_first_corrupt_line(tmp_path: Path, raises_at: Raises) -> None:
    lines = _epochs(5)
    lines[3] = lines[3].replace("4807.0380", "4807.0381")  # checksum no longer matches
    p = _write(tmp_path, lines)
    raises_at(lambda: read_nmea(p, display_name="g.nmea", strict=True), file="g.nmea", line=4,
              field="checksum", match="does not match")
    assert read_nmea(p).solution.n_epochs == 4


def test_adjacent_corrupt_lines_are_an_error(tmp_path: Path, raises_at: Raises) -> None:
    lines = _epochs(50)
    lines[10] = lines[10][:-3] + "*ZZ"
    lines[11] = "garbage from the serial line"
    p = _write(tmp_path, lines)
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=11,
              field="checksum", match="next line is corrupt too")


def test_too_many_corrupt_lines_are_an_error(tmp_path: Path, raises_at: Raises) -> None:
    lines = _epochs(100)
    for k in (20, 60, 120):  # 3 of 200 lines: more than 1 %
        lines[k] = lines[k].replace("*", "X*")
    p = _write(tmp_path, lines)
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=21,
              field="checksum", match="3 of 200 lines are corrupt")
    log = read_nmea(p, max_corrupt_fraction=0.02)  # three RMC lost: their velocity interpolated
    assert log.solution.n_epochs == 100 and len(log.skipped) == 3


def test_non_ascii_and_non_nmea_lines(tmp_path: Path, raises_at: Raises) -> None:
    lines = _epochs(150)
    p = tmp_path / "g.nmea"
    raw = "\n".join(lines).encode("ascii").split(b"\n")
    raw[40] = raw[40][:20] + b"\xff" + raw[40][21:]
    p.write_bytes(b"\n".join(raw) + b"\n")
    log = read_nmea(p)
    assert log.skipped[0][0] == 41 and "non-ASCII" in log.skipped[0][1]
    # an RTKLIB .pos is not NMEA: refused at its first line
    pos = tmp_path / "x.pos"
    pos.write_text("%  GPST  latitude(deg) longitude(deg)\n2025/07/08 19:34:18.499 40.0 -105.0\n")
    raises_at(lambda: read_nmea(pos, display_name="x.pos"), file="x.pos", line=1, field="start",
              match="next line is corrupt too")


# --------------------------------------------------------------------------- fields


@pytest.mark.parametrize(("line", "field", "match"), [
    (_s("GPGGA,120001.00,48x7.0380,N,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,"), "GGA latitude",
     "not ddmm.mmmm"),
    (_s("GPGGA,120001.00,4807.0380,Q,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,"), "GGA N/S", "'Q'"),
    (_s("GPGGA,120001.00,4807.0380,N,01131.0000,E,9,08,0.9,545.4,M,46.9,M,,"), "GGA quality",
     "outside 0..8"),
    (_s("GPGGA,120001.00,4807.0380,N,01131.0000,E,4,08,0.9,,M,46.9,M,,"), "GGA altitude",
     "empty altitude"),
    (_s("GPGGA,126101.00,4807.0380,N,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,"), "GGA time",
     "not a time of day"),
    (_s("GPGGA,120001.00,4867.0380,N,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,"), "GGA latitude",
     "minutes 67.038 >= 60"),
    (_s("GPGGA,120001.00,4807.0380,N"), "GGA longitude", "at least 10"),
    (_s("GPRMC,120001.00,A,4807.0380,N,01131.0000,E,1.0,400.0,230394,,,A"), "RMC course",
     "outside [0, 360]"),
    (_s("GPRMC,120001.00,A,4807.0380,N,01131.0000,E,1.0,40.0,320394,,,A"), "RMC date",
     "not a date"),
    (_s("GPRMC,120001.00,A,4807.0380,N,01131.0000,E,fast,40.0,230394,,,A"), "RMC speed",
     "not a number"),
])
def test_a_malformed_field_names_line_and_field(tmp_path: Path, raises_at: Raises, line: str,
                                                field: str, match: str) -> None:
    p = _write(tmp_path, _epochs(1) + [line])
    raises_at(lambda: read_nmea(p, display_name="g.nmea"), file="g.nmea", line=3, field=field,
              match=match)


# --------------------------------------------------------------------------- talkers, others


@pytest.mark.parametrize("talker", ["GP", "GN", "GL", "GA", "GB"])
def test_talkers_are_accepted(tmp_path: Path, talker: str) -> None:
    sol = _read(tmp_path, [rmc("120000.00", talker=talker), gga("120000.00", talker=talker)])
    assert sol.solution.n_epochs == 1


def test_other_talkers_and_sentences_are_ignored_and_counted(tmp_path: Path) -> None:
    lines = [rmc("120000.00"), gga("120000.00"), gga("120000.00", 1, talker="XX"),
             _s("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00"),
             _s("PGRME,15.0,M,45.0,M,25.0,M"), _s("GNTXT,01,01,02,u-blox AG")]
    log = _read(tmp_path, lines)
    assert log.solution.n_epochs == 1 and log.solution.q[0] == 1
    assert log.counts["ignored"] == 3 and log.counts["ignored talker XX"] == 1


def test_heading_from_hdt_and_ths(tmp_path: Path) -> None:
    lines = [rmc("120000.00"), gga("120000.00"), _s("GPHDT,274.07,T"),
             rmc("120001.00"), gga("120001.00"), _s("GNTHS,12.50,A"),
             rmc("120002.00"), gga("120002.00"), _s("GNTHS,13.00,V"),  # invalid: ignored
             rmc("120003.00"), gga("120003.00"), _s("HEHDT,,T")]
    log = _read(tmp_path, lines)
    np.testing.assert_array_equal(log.heading_deg, [274.07, 12.5, np.nan, np.nan])
    assert log.has_heading and log.to_dict()["n_heading"] == 2


def test_vtg_velocity_when_rmc_has_none(tmp_path: Path) -> None:
    lines = []
    for k in range(3):
        hms = f"12000{k}.00"
        lines += [rmc(hms, status="V"), _s("GPVTG,180.0,T,,M,2.0,N,3.704,K,A"), gga(hms)]
    sol = _read(tmp_path, lines).solution
    assert sol.v_n_m_s is not None and sol.v_e_m_s is not None
    np.testing.assert_allclose(sol.v_n_m_s, -2.0 * KNOT_M_S)
    np.testing.assert_allclose(sol.v_e_m_s, 0.0, atol=1e-12)


def test_no_speed_at_all_means_no_velocity(tmp_path: Path) -> None:
    lines = [_s("GPZDA,120000.00,23,03,1994,,"), gga("120000.00"), gga("120001.00"),
             gga("120002.00")]
    log = _read(tmp_path, lines)
    assert log.solution.v_n_m_s is None and any("no velocity" in n for n in log.notes)


def test_empty_geoid_separation_is_noted(tmp_path: Path) -> None:
    log = _read(tmp_path, [rmc("120000.00"), gga("120000.00", sep="")])
    assert log.solution.h_m[0] == pytest.approx(545.4)
    assert any("geoid separation empty" in n for n in log.notes)
