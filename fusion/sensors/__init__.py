"""The inertial sensors: volts or logged units -> body-frame specific force and turn rate.

``calibration`` (eq. (1), (20), (21) inverted; the rest phase and turn-on biases of a DAQ run),
``imu_log_calibration`` (the same for an IMU log in physical units), ``mounting`` (IMU axes ->
body), ``attitude`` (roll and pitch from the gyros held to the GPS grade and gravity),
``slopes`` (the specific force levelled before eq. (3)), ``mounting_check`` (residual yaw of
the mounting from straights).
"""
