"""The Reach arms' devices: which device ID moves which joint, in which unit, and what a
HARDWARE_STATUS report's flags mean in words.

Each joint of a Reach arm is its own device on the bus, numbered from the jaws (0x01) to
the base. Rotary joints take radians; the jaws take millimetres of opening, which the
robot's URDF models as a prismatic joint in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

from console.reach.packets import BROADCAST


@dataclass(frozen=True)
class Axis:
    """One joint's device: ``joint`` (the URDF's name) on ``device_id``; ``to_wire``
    scales the URDF's unit to the device's (1000: metres to mm for the jaws)."""

    joint: str
    device_id: int
    to_wire: float = 1.0


@dataclass(frozen=True)
class ReachArm:
    """One arm model's devices, base first (as the URDF's chain)."""

    name: str
    axes: tuple[Axis, ...]

    @property
    def device_ids(self) -> tuple[int, ...]:
        return tuple(a.device_id for a in self.axes)

    def axis_of(self, device_id: int) -> Axis | None:
        return next((a for a in self.axes if a.device_id == device_id), None)


ALPHA_5 = ReachArm("reach_alpha5", (
    Axis("axis_e", 0x05),  # base rotate
    Axis("axis_d", 0x04),  # shoulder bend
    Axis("axis_c", 0x03),  # elbow bend
    Axis("axis_b", 0x02),  # wrist rotate
    Axis("axis_a", 0x01, 1000.0),  # jaws, mm
))
BRAVO_7 = ReachArm("reach_bravo7", (
    Axis("axis_g", 0x07),  # base rotate
    Axis("axis_f", 0x06),  # shoulder bend
    Axis("axis_e", 0x05),  # elbow bend
    Axis("axis_d", 0x04),  # forearm rotate
    Axis("axis_c", 0x03),  # wrist bend
    Axis("axis_b", 0x02),  # end-effector rotate
    Axis("axis_a", 0x01, 1000.0),  # jaws, mm
))
ARMS = {a.name: a for a in (ALPHA_5, BRAVO_7)}
EVERY_DEVICE = BROADCAST

# HARDWARE_STATUS: four bytes of flags, each bit a fault, in the console's words.
_FAULTS: tuple[dict[int, str], ...] = (
    {0x80: "flash memory fault", 0x40: "humidity high", 0x20: "temperature high",
     0x10: "serial communication fault", 0x08: "CRC error",
     0x04: "motor driver fault", 0x02: "encoder fault", 0x01: "encoder fault"},
    {0x80: "axis order wrong", 0x40: "no motor detected", 0x20: "over current",
     0x10: "inner encoder fault", 0x08: "device ID conflict", 0x04: "pressure high",
     0x02: "motor driver under-voltage", 0x01: "motor driver temperature high"},
    {0x08: "service due"},
    {0x10: "supply voltage low", 0x01: "no position report"},
)


def hardware_faults(flags: bytes) -> tuple[str, ...]:
    """The faults a HARDWARE_STATUS report's four bytes set, in words (unknown bits as
    "unknown fault flag B:0x02"); none when every flag is clear."""
    said: list[str] = []
    for index, (byte, names) in enumerate(zip(flags, _FAULTS, strict=False)):
        for bit in (0x80, 0x40, 0x20, 0x10, 0x08, 0x04, 0x02, 0x01):
            if byte & bit:
                name = names.get(bit, f"unknown fault flag {'ABCD'[index]}:{bit:#04x}")
                if name not in said:
                    said.append(name)
    return tuple(said)
