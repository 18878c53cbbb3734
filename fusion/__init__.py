"""fusion: the numerical core of the IMU/DGPS field-run service.

Implements Dorobantu & Zebhauser, "Field Evaluation of a Low-Cost Strapdown IMU by means GPS"
(1998): calibration of the inertial sensors (eq. 1, 20, 21), synchronisation of the DAQ to GPS
time from the PPS/marker channel, 2-D strapdown mechanisation (eq. 3, Fig. 6), DGPS processing
of two rover antennas, and the 5-state linearized Kalman filter of section V.

The contract every module follows
---------------------------------
Frames
    n  local NED about the run's ``base_llh`` (north, east, down), metres.
    b  body: x forward, y right, z down.
    Heading ``psi`` is the rotation from n to b about down: 0 = north, pi/2 = east.
    ``C_b^n(psi)`` (eq. 14) maps body horizontal vectors to (north, east).
Units
    SI inside: metres, seconds, radians, m/s^2, rad/s. Degrees and g only at the edges
    (readers and writers), and then the name says so (``heading_deg``, ``f_g``).
Time
    One time base: ``t_gps_s`` = continuous seconds of GPS time since the GPS epoch
    1980-01-06T00:00:00 (no leap seconds inside GPS time). Week / seconds-of-week only at the
    edges (``fusion.timing.timebase``).
Names
    Quantities carry frame and unit: ``t_gps_s``, ``p_ned_m``, ``v_n_m_s``, ``f_b_m_s2``,
    ``omega_z_rad_s``, ``psi_rad``, ``sd_north_m``.
Errors
    Bad input raises ``fusion.errors.InputFormatError`` naming the file, the line or epoch and
    the field; bad settings raise ``ConfigError`` naming the key; data that cannot be processed
    (no PPS, no rest phase, no overlap) raises ``ProcessingError``.
Dependencies
    numpy, scipy, numba, pymap3d. Never web, database, queue or file-store code.
"""

__version__ = "0.1.0"
