"""The settings of the real drive (drive_0708) as the repository's example files hold them.

``docs/examples/drive_0708.imulog.json`` is the drive's bundle (mounting, delays, lever arms);
``docs/examples/drive_0708.config.json`` is the augmented filter tuned for its MEMS IMU (100 Hz;
rest noise 0.12 m/s^2 and 0.33 deg/s per sample, engine running; coarse grid on positions every
4 s): accelerometer noise above the rest figure for what the 2-D model leaves out, short
correlation time accelerometer biases for the residual slope terms, ZUPT thresholds opened for
the engine vibration; the lever arm is zero because the loader already moved the positions to
the IMU.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
BUNDLE: dict[str, Any] = json.loads((EXAMPLES / "drive_0708.imulog.json").read_text())
CONFIG: dict[str, Any] = json.loads((EXAMPLES / "drive_0708.config.json").read_text())
MOUNTING_RPY_DEG: tuple[tuple[float, float, float], ...] = tuple(
    (float(r[0]), float(r[1]), float(r[2])) for r in BUNDLE["mounting_rpy_deg"])
AUGMENTED: dict[str, Any] = dict(CONFIG["augmented"])
