"""CLI: python -m fusion.simulate OUT_DIR [options] (writes one complete recording)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from datetime import UTC, datetime
from pathlib import Path

from fusion.errors import ConfigError
from fusion.simulate.params import ENCODINGS, SimParams, drive_at_speed_params, walk_params
from fusion.simulate.run import simulate_run

#: --scenario: the circuit with the paper's rest phase (the default), or a start in motion
SCENARIOS = {
    "drive-at-speed": lambda: drive_at_speed_params(),
    "walk": lambda: walk_params(),
    "walk-moving": lambda: walk_params(start_at_speed=True, rest0_s=0.0, duration_s=240.0),
}


def _parse_date(text: str) -> datetime:
    value = datetime.fromisoformat(text.replace("Z", "+00:00"))
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def build_parser() -> argparse.ArgumentParser:
    d = SimParams()
    ap = argparse.ArgumentParser(
        prog="python -m fusion.simulate",
        description="Write a simulated field recording (run.json + files) with its truth.",
    )
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument(
        "--minutes",
        type=float,
        default=None,
        help="total DAQ duration (default: rest + the default laps + rest)",
    )
    ap.add_argument("--lat", type=float, default=d.base_lat_deg, help="base latitude, deg")
    ap.add_argument("--lon", type=float, default=d.base_lon_deg, help="base longitude, deg")
    ap.add_argument("--height", type=float, default=d.base_h_m, help="base ellipsoidal h, m")
    ap.add_argument(
        "--date",
        type=_parse_date,
        default=d.start_utc,
        help="UTC of the DAQ's first sample, ISO 8601",
    )
    ap.add_argument("--clock-ppm", type=float, default=d.clock_ppm)
    ap.add_argument(
        "--outage",
        type=float,
        nargs=2,
        action="append",
        default=[],
        metavar=("START_S", "END_S"),
        help="GPS outage, s since the DAQ's first sample (repeatable)",
    )
    ap.add_argument(
        "--azimuth-deg",
        type=float,
        default=d.antenna_1_to_2_azimuth_in_body_deg,
        help="direction antenna 1 -> 2 in the body frame",
    )
    ap.add_argument("--encoding", choices=ENCODINGS, default=d.encoding)
    ap.add_argument("--rate-hz", type=float, default=d.sample_rate_hz)
    ap.add_argument("--laps", type=float, default=d.laps)
    ap.add_argument("--speed", type=float, default=d.speed_m_s, help="m/s")
    ap.add_argument("--stops", type=int, default=d.stops)
    ap.add_argument("--rest0", type=float, default=None,
                    help=f"initial rest, s (>= 120; default {d.rest0_s}, less for short runs)")
    ap.add_argument("--rest1", type=float, default=None,
                    help=f"final rest, s (default {d.rest1_s}, less for short runs)")
    ap.add_argument("--missing-pps", type=int, default=d.missing_pps)
    ap.add_argument("--marker-swallows-pps", action="store_true")
    ap.add_argument("--scenario", choices=("circuit", *SCENARIOS), default="circuit",
                    help="circuit: the options above; drive-at-speed: starts at 12 m/s with no "
                         "rest phase; walk: a handheld walk after a rest phase; walk-moving: "
                         "the walk started walking (fusion.simulate.params); with a scenario "
                         "only the seed, date, base, clock, rate, encoding, outages, missing "
                         "PPS and --minutes apply")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    d = SimParams()
    duration_s = None if args.minutes is None else 60.0 * args.minutes
    rest0, rest1 = args.rest0, args.rest1
    if duration_s is not None:  # short runs: shorter rests unless given
        rest0 = rest0 if rest0 is not None else max(120.0, min(d.rest0_s, 0.3 * duration_s))
        rest1 = rest1 if rest1 is not None else min(d.rest1_s, 0.1 * duration_s)
    params = SimParams(
        seed=args.seed,
        start_utc=args.date,
        base_lat_deg=args.lat,
        base_lon_deg=args.lon,
        base_h_m=args.height,
        duration_s=duration_s,
        clock_ppm=args.clock_ppm,
        outages=tuple((float(a), float(b)) for a, b in args.outage),
        antenna_1_to_2_azimuth_in_body_deg=args.azimuth_deg,
        encoding=args.encoding,
        sample_rate_hz=args.rate_hz,
        laps=args.laps,
        speed_m_s=args.speed,
        stops=args.stops,
        rest0_s=d.rest0_s if rest0 is None else rest0,
        rest1_s=d.rest1_s if rest1 is None else rest1,
        missing_pps=args.missing_pps,
        marker_swallows_pps=args.marker_swallows_pps,
    )
    if args.scenario != "circuit":
        base = SCENARIOS[args.scenario]()
        params = dataclasses.replace(
            base, seed=args.seed, start_utc=args.date, base_lat_deg=args.lat,
            base_lon_deg=args.lon, base_h_m=args.height, clock_ppm=args.clock_ppm,
            outages=params.outages, encoding=args.encoding, sample_rate_hz=args.rate_hz,
            missing_pps=args.missing_pps, marker_swallows_pps=args.marker_swallows_pps,
            duration_s=base.duration_s if duration_s is None else duration_s)
    try:
        result = simulate_run(args.out_dir, params)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result.summary(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
