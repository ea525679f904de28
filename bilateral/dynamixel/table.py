"""The Dynamixel X-series control table (Protocol 2.0) and the CRANE-X7's servo map.

Addresses, sizes, defaults and units are ROBOTIS's (XM430-W350 and XM540-W270 share the table;
docs/reference/dynamixel.md). Each arm has servos 2-9 on its own bus: IDs 2-8 are the
paper's joints 0-6, ID 9 the gripper.
"""

from __future__ import annotations

from dataclasses import dataclass

from robot_model import spec

XM430, XM540 = 1020, 1120
MODEL_NAMES = {XM430: "XM430-W350", XM540: "XM540-W270"}
#: Servo ID of each of the paper's joints 0-7.
SERVO_IDS = (2, 3, 4, 5, 6, 7, 8, 9)
#: Model number of each joint's servo (from robot_model.spec).
SERVO_MODELS = tuple(XM540 if j.servo == "XM540-W270" else XM430 for j in spec.ARM_JOINTS)

#: Goal/Present Current unit [A].
CURRENT_UNIT_A = 2.69e-3
#: Present Velocity unit [rad/s] (0.229 rpm).
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * 3.141592653589793 / 60.0
#: Encoder counts per turn; raw 2048 is the joint's zero.
COUNTS_PER_TURN = 4096
CENTER_COUNT = 2048
#: Present Input Voltage unit [V].
VOLTAGE_UNIT_V = 0.1
#: Baud Rate register value -> bits per second.
BAUD_RATES = {0: 9_600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}  # fmt: skip
#: Operating Mode register values.
CURRENT_MODE, VELOCITY_MODE, POSITION_MODE, CURRENT_POSITION_MODE = 0, 1, 3, 5
#: Bus Watchdog unit [s].
BUS_WATCHDOG_UNIT_S = 0.020

# Hardware Error Status bits.
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_ENCODER, HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 1, 4, 8, 16, 32
HW_ERROR_NAMES = {
    HW_INPUT_VOLTAGE: "input voltage",
    HW_OVERHEATING: "overheating",
    HW_ENCODER: "motor encoder",
    HW_ELECTRICAL_SHOCK: "electrical shock",
    HW_OVERLOAD: "overload",
}
# Status packet error field: bit 7 is the alert bit, bits 0-6 the error number.
ALERT_BIT = 0x80
ERR_RESULT, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE = 1, 2, 3, 4
ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 5, 6, 7


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int
    access: str  # "R" or "RW"
    eeprom: bool
    signed: bool = False
    low: int | None = None  # valid range of a written value (None: the size's range)
    high: int | None = None


# fmt: off
REGISTERS = (
    Register("model_number", 0, 2, "R", True),
    Register("firmware_version", 6, 1, "R", True),
    Register("id", 7, 1, "RW", True, low=0, high=252),
    Register("baud_rate", 8, 1, "RW", True, low=0, high=7),
    Register("return_delay_time", 9, 1, "RW", True, low=0, high=254),
    Register("drive_mode", 10, 1, "RW", True, low=0, high=13),
    Register("operating_mode", 11, 1, "RW", True, low=0, high=16),
    Register("homing_offset", 20, 4, "RW", True, signed=True, low=-1_044_479, high=1_044_479),
    Register("temperature_limit", 31, 1, "RW", True, low=0, high=100),
    Register("max_voltage_limit", 32, 2, "RW", True, low=60, high=160),
    Register("min_voltage_limit", 34, 2, "RW", True, low=60, high=160),
    Register("current_limit", 38, 2, "RW", True, low=0),  # high: the model's maximum
    Register("max_position_limit", 48, 4, "RW", True, low=0, high=4095),
    Register("min_position_limit", 52, 4, "RW", True, low=0, high=4095),
    Register("shutdown", 63, 1, "RW", True, low=0, high=255),
    Register("torque_enable", 64, 1, "RW", False, low=0, high=1),
    Register("led", 65, 1, "RW", False, low=0, high=1),
    Register("status_return_level", 68, 1, "RW", False, low=0, high=2),
    Register("hardware_error_status", 70, 1, "R", False),
    Register("bus_watchdog", 98, 1, "RW", False, low=0, high=127),
    Register("goal_current", 102, 2, "RW", False, signed=True),  # range: +-current_limit
    Register("goal_position", 116, 4, "RW", False, signed=True, low=0, high=4095),
    Register("realtime_tick", 120, 2, "R", False),
    Register("moving", 122, 1, "R", False),
    Register("present_current", 126, 2, "R", False, signed=True),
    Register("present_velocity", 128, 4, "R", False, signed=True),
    Register("present_position", 132, 4, "R", False, signed=True),
    Register("present_input_voltage", 144, 2, "R", False),
    Register("present_temperature", 146, 1, "R", False),
)
# fmt: on
BY_NAME = {r.name: r for r in REGISTERS}
BY_ADDRESS = {r.address: r for r in REGISTERS}
TABLE_SIZE = 147
#: The block one Sync Read fetches per servo: present current, velocity, position (10 bytes).
PRESENT_BLOCK = (126, 10)
#: Present Input Voltage and Present Temperature (3 bytes), read one servo per tick.
HEALTH_BLOCK = (144, 3)
#: The largest Current Limit of each model [units of 2.69 mA].
MAX_CURRENT_LIMIT = {XM430: 1193, XM540: 2047}


def defaults(model: int, servo_id: int) -> dict[str, int]:
    """Factory values of one servo's registers (the emulator's power-on table)."""
    return {
        "model_number": model,
        "firmware_version": 48,
        "id": servo_id,
        "baud_rate": 1,
        "return_delay_time": 250,
        "drive_mode": 0,
        "operating_mode": POSITION_MODE,
        "homing_offset": 0,
        "temperature_limit": 80,
        "max_voltage_limit": 160,
        "min_voltage_limit": 95,
        "current_limit": MAX_CURRENT_LIMIT[model],
        "max_position_limit": 4095,
        "min_position_limit": 0,
        "shutdown": 52,
        "torque_enable": 0,
        "led": 0,
        "status_return_level": 2,
        "hardware_error_status": 0,
        "bus_watchdog": 0,
        "goal_current": 0,
        "goal_position": CENTER_COUNT,
        "realtime_tick": 0,
        "moving": 0,
        "present_current": 0,
        "present_velocity": 0,
        "present_position": CENTER_COUNT,
        "present_input_voltage": 120,
        "present_temperature": 30,
    }


def encode(value: int, size: int) -> bytes:
    """Little-endian bytes of ``value`` (two's complement when negative)."""
    return int(value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def decode(data: bytes, signed: bool) -> int:
    """The little-endian integer in ``data``, signed or not."""
    return int.from_bytes(bytes(data), "little", signed=signed)


def hardware_error_text(status: int) -> str:
    """'overload, overheating' for a Hardware Error Status value ('none' for 0)."""
    names = [text for bit, text in HW_ERROR_NAMES.items() if status & bit]
    return ", ".join(names) if names else "none"
