"""How good is a solution: against truth, against the GNSS epochs it did not use, and its own
consistency.

``reference`` (truth or the fixed carrier-phase spline at every IMU sample), ``metrics``
(errors while driving, outages, NIS, whiteness, sigma honesty), ``withheld`` (errors at the
epochs not used for updates), ``scores`` (the augmented model's comparison helpers),
``degrade`` (noisier copies of a recording for evaluation).
"""
