"""The real CRANE-X7 behind the session: Dynamixel X servos over Protocol 2.0.

``table`` (the control table: addresses, units, models), ``calibration`` (raw counts <-> joint
angles, torque <-> Goal Current), ``clock`` (the absolute-deadline 2 ms period), ``backend``
(:class:`DynamixelArms`, an :class:`bilateral.arms.ArmPair` over ``dynamixel-sdk``),
``protocol`` and ``emulator`` (this project's own Protocol 2.0 servos on pseudo-terminals,
driven by the MuJoCo scene), ``cli`` (``bilateral-dynamixel``: serve, scan, calibrate).
"""
