"""Navigation: the strapdown mechanisation and the filters that aid it.

``strapdown`` (2-D mechanisation, eq. (3), Fig. 6), ``schedule`` and ``measurements`` (which
GPS epochs update the filter, each at its exact GPS time), ``kalman`` (the paper's 5-state LKF
of section V: eq. (16), (17), van Loan Q, Joseph update; numba), ``smoother`` (RTS),
``models`` (the augmented filter: bias and scale-factor states, NHC, ZUPT, lever arm),
``engine`` (the configured filter on prepared inputs).
"""
