"""The system's rates, defined once: the 500 Hz control tick and the 50 Hz camera (paper,
Experimental setup: control at 500 Hz, images and the network at 50 Hz)."""

CONTROL_RATE_HZ = 500
CONTROL_PERIOD_S = 1.0 / CONTROL_RATE_HZ  # 2 ms: one control tick = one physics step
CAMERA_RATE_HZ = 50
TICKS_PER_FRAME = CONTROL_RATE_HZ // CAMERA_RATE_HZ  # 10: the policy steps every 10th tick


def ticks(seconds: float) -> int:
    """Whole control ticks in ``seconds`` (rounded)."""
    return int(round(seconds * CONTROL_RATE_HZ))
