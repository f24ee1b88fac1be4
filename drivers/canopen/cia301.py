"""CiA 301 in words: NMT states and commands, the emergency error codes' classes and the error register's bits, for
the rig's messages and records."""

from __future__ import annotations

NMT_STATES = {0x00: "BOOT-UP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
NMT_COMMANDS = {
    0x01: "start", 0x02: "stop", 0x80: "enter pre-operational", 0x81: "reset node", 0x82: "reset communication"
}  # fmt: skip
#: CiA 301 emergency error codes by class (most specific first): the words of an EMCY's trip
EMCY_CLASSES = (
    (0x8110, 0xFFFF, "CAN overrun (objects lost)"), (0x8120, 0xFFFF, "CAN in error passive mode"),
    (0x8130, 0xFFFF, "life guard or heartbeat error"), (0x8140, 0xFFFF, "recovered from bus-off"),
    (0x8210, 0xFFFF, "PDO not processed: length error"), (0x8220, 0xFFFF, "PDO length exceeded"),
    (0x2100, 0xFF00, "current, device input side"), (0x2200, 0xFF00, "current inside the device"),
    (0x2300, 0xFF00, "current, device output side"), (0x3100, 0xFF00, "mains voltage"),
    (0x3200, 0xFF00, "voltage inside the device"), (0x3300, 0xFF00, "output voltage"),
    (0x4100, 0xFF00, "ambient temperature"), (0x4200, 0xFF00, "device temperature"),
    (0x5000, 0xFF00, "device hardware"), (0x6100, 0xFF00, "internal software"), (0x6200, 0xFF00, "user software"),
    (0x6300, 0xFF00, "data set"), (0x7000, 0xFF00, "additional modules"), (0x7100, 0xFF00, "monitoring: a module"),
    (0x7300, 0xFF00, "sensor"), (0x8100, 0xFF00, "communication"), (0x8200, 0xFF00, "protocol error"),
    (0x9000, 0xFF00, "external error"), (0xF000, 0xFF00, "additional functions"),
    (0xFF00, 0xFF00, "device specific"), (0x1000, 0xFF00, "generic error"),
)  # fmt: skip
#: the error register's bits (0x1001)
ERROR_REGISTER_BITS = ("generic", "current", "voltage", "temperature", "communication", "device profile", "reserved",
                       "manufacturer specific")  # fmt: skip


def emcy_words(code: int, register: int) -> tuple[str, str]:
    """An EMCY's error code and error register in words (CiA 301)."""
    what = next((d for c, m, d in EMCY_CLASSES if code & m == c), "no class known")
    bits = [name for i, name in enumerate(ERROR_REGISTER_BITS) if register >> i & 1]
    return what, ", ".join(bits) or "none"
