"""Filter models beyond the paper's 5-state LKF (``fusion.nav.kalman``).

``augmented``: sensor biases (and scale factors) as states, EKF (closed loop) or LKF (open
loop), non-holonomic and zero-velocity pseudo-measurements, lever arm, RTS smoothing.
"""

from fusion.nav.models.augmented import AugmentedResult, run_augmented
from fusion.nav.models.settings import AugmentedSettings

__all__ = ["AugmentedResult", "AugmentedSettings", "run_augmented"]
