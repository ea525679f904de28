"""Generate the link's DBC files (``bilateral/dbc/*.dbc``) from the codec's constants, so that the
published files and the code cannot disagree (tests/test_dbc.py compares them).

- ``crane_x7_bilateral_fd.dbc``: one 64-byte CAN-FD message per sender (leader 0x100, follower
  0x110, policy 0x120): tick, echo, theta_0..7, omega_0..7, tau_0..7, flags, session, epoch,
  hold, crc32.
- ``crane_x7_bilateral_classic.dbc``: ten 8-byte messages per sender (ID + part 0..9): parts
  0..7 part, seq, three of the 24 values, crc8; part 8 tick, epoch, flags, hold; part 9
  session, echo, crc16 (over the whole message).

Values are int16 with the codec's factors (theta 1e-4 rad, omega 1e-3 rad/s, tau^res 1e-3 Nm),
little endian. Regenerate the files with ``python tools/make_dbc.py``.
"""

from __future__ import annotations

from pathlib import Path

from bilateral.codec import (
    BASE_ID,
    CLASSIC_DBC,
    CLASSIC_HEAD,
    CLASSIC_PARTS,
    CLASSIC_VALUE_PARTS,
    DBC_DIR,
    FD_DBC,
    SCALE,
    SENDER_NAMES,
    VALUE_NAMES,
)

SENDERS = SENDER_NAMES
UNITS = ("rad", "rad/s", "Nm")


def value_name(index: int) -> str:
    """Name of value ``index`` of the 24 (theta_0 .. tau_7)."""
    return VALUE_NAMES[index]


def _value_signal(index: int, start: int):
    from cantools.database import Signal
    from cantools.database.conversion import LinearConversion

    unit = UNITS[index // 8]
    scale = float(SCALE[index])
    return Signal(
        value_name(index),
        start,
        16,
        byte_order="little_endian",
        is_signed=True,
        conversion=LinearConversion(scale, 0.0, False),
        minimum=-32768 * scale,
        maximum=32767 * scale,
        unit=unit,
    )


def _plain(name: str, start: int, length: int, comment: str):
    from cantools.database import Signal

    return Signal(name, start, length, byte_order="little_endian", comment=comment)


def fd_database():
    from cantools.database import Database, Message, Node

    messages = []
    for sender, name in SENDERS.items():
        signals = [
            _plain("tick", 0, 32, "send tick (2 ms) on the sender's clock"),
            _plain("echo", 32, 32, "newest peer tick the sender accepted (0xFFFFFFFF: none)"),
            *[_value_signal(i, 64 + 16 * i) for i in range(24)],
            _plain("flags", 448, 8, "bit 0: the sender is in its safe state"),
            _plain("session", 456, 8, "the rig's bus session (bilateral --session-id)"),
            _plain("epoch", 464, 8, "bumped at every start and episode of the sender"),
            _plain("hold", 472, 8, "ticks from accepting the echoed tick to this send"),
            _plain("crc32", 480, 32, "CRC-32 (zlib) over bytes 0..59"),
        ]
        messages.append(
            Message(
                BASE_ID | sender << 4,
                f"{name}_response",
                64,
                signals,
                senders=[name],
                is_fd=True,
                comment=f"{name}: theta, omega, tau^res of joints 0-7",
            )
        )
    from collections import OrderedDict

    from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
    from cantools.database.can.formats.dbc.dbc_attribute_definition import (
        DbcAttributeDefinition,
    )
    from cantools.database.can.formats.dbc.dbc_specifics import DbcSpecifics

    # BusType "CAN FD" makes the writer mark every message StandardCAN_FD (VFrameFormat).
    bus_type = DbcAttributeDefinition("BusType", default_value="CAN", type_name="STRING")
    specifics = DbcSpecifics(
        attributes=OrderedDict(BusType=DbcAttribute("CAN FD", bus_type)),
        attribute_definitions=OrderedDict(BusType=bus_type),
    )
    return Database(
        messages, [Node(n) for n in SENDERS.values()], version="1", dbc_specifics=specifics
    )


def classic_database():
    from cantools.database import Database, Message, Node

    messages = []
    for sender, name in SENDERS.items():
        for part in range(CLASSIC_PARTS):
            head = [
                _plain("part", 0, 4, "part index 0..9"),
                _plain("seq", 4, 4, "4-bit message number, the same in all 10 parts"),
            ]
            if part < CLASSIC_VALUE_PARTS:
                body = [
                    *[_value_signal(3 * part + i, 8 + 16 * i) for i in range(3)],
                    _plain("crc8", 56, 8, "CRC-8/AUTOSAR over bytes 0..6"),
                ]
                what = f"values {3 * part}..{3 * part + 2} of the 24"
            elif part == CLASSIC_HEAD:
                body = [
                    _plain("tick", 8, 32, "send tick (2 ms) on the sender's clock"),
                    _plain("epoch", 40, 8, "bumped at every start and episode of the sender"),
                    _plain("flags", 48, 8, "bit 0: the sender is in its safe state"),
                    _plain("hold", 56, 8, "ticks from accepting the echoed tick to this send"),
                ]
                what = "tick, epoch, flags, hold"
            else:
                body = [
                    _plain("session", 8, 8, "the rig's bus session (bilateral --session-id)"),
                    _plain("echo", 16, 32, "newest peer tick the sender accepted"),
                    _plain("crc16", 48, 16, "CRC-16/CCITT-FALSE over the whole message"),
                ]
                what = "session, echo, message CRC-16"
            messages.append(
                Message(
                    BASE_ID | sender << 4 | part,
                    f"{name}_part{part}",
                    8,
                    head + body,
                    senders=[name],
                    comment=f"{name}: {what}",
                )
            )
    return Database(messages, [Node(n) for n in SENDERS.values()], version="1")


def dbc_texts() -> dict[Path, str]:
    texts = {FD_DBC: fd_database(), CLASSIC_DBC: classic_database()}
    return {path: db.as_dbc_string().replace("\r\n", "\n") for path, db in texts.items()}


def write_files() -> list[Path]:
    DBC_DIR.mkdir(exist_ok=True)
    for path, text in dbc_texts().items():
        path.write_text(text)
    return list(dbc_texts())


if __name__ == "__main__":
    for path in write_files():
        print(f"wrote {path}")
