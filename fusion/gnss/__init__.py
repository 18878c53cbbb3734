"""GNSS solutions -> tracks in the local NED frame.

``track`` (local NED about ``base_llh``, the two-antenna centre and baseline heading, the
baseline length error of Fig. 9, velocities by eq. (6), central differences or a spline;
single-antenna tracks with the heading from the velocity), ``lever_arm`` (antenna -> IMU).
"""
