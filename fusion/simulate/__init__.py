"""fusion.simulate: complete simulated field recordings in the shared formats, with truth.

``simulate_run(out_dir, SimParams(...)) -> SimResult`` writes run.json, calibration.json,
daq.txt / daq.bin, rover{1,2}_{cp,pr}.pos, truth.csv and truth_extra.json; the CLI is
``python -m fusion.simulate OUT_DIR [--seed N] [--minutes M] ...``.
"""

from fusion.simulate.params import SimParams
from fusion.simulate.run import SimResult, SimTruth, simulate_run

__all__ = ["SimParams", "SimResult", "SimTruth", "simulate_run"]
