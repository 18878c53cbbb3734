"""Time: every sample on one GPS time base (``t_gps_s``).

``timebase`` (GPS week / seconds of week, calendar, the leap-second table), ``timesync`` (the
paper's DAQ: sub-sample PPS edges, PPS vs marker, the DAQ clock fit, the absolute second from
the marker), ``ticksync`` (a logger's device tick -> GPS time from RTKLIB ``.tag`` files),
``timeoffset`` (the residual IMU-to-GPS offset from the yaw rate against the GPS course).
"""
