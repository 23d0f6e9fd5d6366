"""Write ``hdt_adroit.urdf``: a 7-joint HDT-style arm with a two-finger-and-thumb hand.

The numbers come from HDT's own public 7-joint arm description (written out, with where
this model departs from it, in ``docs/robots.md``): joint order, limits, speed limits,
segment lengths and the hand's joint placements. Composing that
table's frames literally does not give an arm that hangs straight at any joint-4 angle, so the
frames here are laid out afresh, all aligned with the base at zero, with each joint's role
taken from the study (section 4.2.3.2): joint 1 shoulder yaw, 2 shoulder pitch, 3 upper-arm
roll, 4 elbow (zero shifted by +pi/2 so that every joint at zero hangs the arm straight
down), 5-7 the wrist (roll, yaw, pitch with the arm straight), and joint 7's lower limit is
the study's -1.57 rad. The tool frame sits between the knuckles with z along the fingers;
the study's initial pose (x -0.268, y -0.070, z -0.614 m; rpy 3.136, -1.343, -3.134) is
reachable with orientation, which a test checks.

Visual geometry is simple: a cylinder along every link offset, a box for the palm and
fingers, so the model reads as an arm and hand without anyone's mesh files. The collision
geometry is the same shapes.

Run ``python robot_description/hdt_adroit/make_urdf.py`` to regenerate; a test checks the
committed file is what this script writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PI = math.pi
HALF_PI = PI / 2

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 | None = None  # None: fixed joint
    lower_rad: float = 0.0
    upper_rad: float = 0.0
    velocity_rad_s: float = 0.0
    effort: float = 50.0


@dataclass
class Link:
    name: str
    visuals: list[str] = field(default_factory=list)


GREY = "arm_grey"
DARK = "joint_dark"
ORANGE = "hand_orange"


def _rpy_aligning_z(v: np.ndarray) -> Vec3:
    """Roll-pitch-yaw of a rotation taking +z onto the direction of v (for cylinders)."""
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        return (0.0, 0.0, 0.0)
    d = v / n
    # Rotate about y by pitch then about z by yaw: R = Rz(yaw) Ry(pitch); R e_z = d.
    pitch = math.acos(max(-1.0, min(1.0, d[2])))
    yaw = math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > 1e-9 else 0.0
    return (0.0, pitch, yaw)


def _fmt(v: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(x):.12g}" if abs(float(x)) > 1e-12 else "0" for x in v)


def cylinder_between(
    a: np.ndarray, b: np.ndarray, radius_m: float, material: str
) -> str:
    """A cylinder visual from point a to point b in the link frame."""
    v = b - a
    length = float(np.linalg.norm(v))
    centre = (a + b) / 2
    return (
        f'    <visual>\n      <origin xyz="{_fmt(centre)}" rpy="{_fmt(_rpy_aligning_z(v))}"/>\n'
        f'      <geometry><cylinder radius="{radius_m:g}" length="{length:.6g}"/></geometry>\n'
        f'      <material name="{material}"/>\n    </visual>'
    )


def box_at(centre: Vec3, size: Vec3, material: str, rpy: Vec3 = (0.0, 0.0, 0.0)) -> str:
    return (
        f'    <visual>\n      <origin xyz="{_fmt(centre)}" rpy="{_fmt(rpy)}"/>\n'
        f'      <geometry><box size="{_fmt(size)}"/></geometry>\n'
        f'      <material name="{material}"/>\n    </visual>'
    )


def joint_housing(axis: Vec3, radius_m: float = 0.045, length_m: float = 0.07) -> str:
    """A short dark cylinder around a joint axis at the link origin."""
    a = np.asarray(axis, dtype=float)
    return cylinder_between(-a * length_m / 2, a * length_m / 2, radius_m, DARK)


ARM_JOINTS: list[Joint] = [
    # Shoulder: yaw about the vertical, then pitch (positive swings the arm forward, to -x).
    Joint("joint1", "base_link", "link1", (0, 0, -0.082642), (0, 0, 0), (0, 0, 1),
          -PI, HALF_PI, 0.4, 200.0),
    Joint("joint2", "link1", "link2", (0, 0, -0.07526), (0, 0, 0), (0, 1, 0),
          -0.262, PI, 0.4, 200.0),
    # Upper arm (0.24 m from the shoulder to the elbow) with its roll joint.
    Joint("joint3", "link2", "link3", (0, 0, -0.1), (0, 0, 0), (0, 0, 1),
          -PI, PI, 0.4, 150.0),
    # Elbow, zero shifted by pi/2 from HDT's description so that zero hangs straight; its
    # larger range (135 degrees) folds the forearm back towards +x, the elbow-forward
    # posture of the study's initial pose (shoulder pitched forward, wrist bent down).
    Joint("joint4", "link3", "link4", (0, 0, -0.140026), (0, 0, 0), (0, 1, 0),
          -PI / 4 - HALF_PI, PI - HALF_PI, 0.4, 150.0),
    # Wrist: with the arm straight down joint 5 rolls, joint 6 yaws, joint 7 pitches
    # (study section 4.2.3.2).
    Joint("joint5", "link4", "link5", (0, 0, -0.118218), (0, 0, 0), (1, 0, 0),
          -PI, PI, 2.094, 60.0),
    Joint("joint6", "link5", "link6", (0, 0, -0.0566728), (0, 0, 0), (0, 0, -1),
          -HALF_PI, HALF_PI, 2.094, 60.0),
    Joint("joint7", "link6", "link7", (0, 0, -0.05), (0, 0, 0), (0, 1, 0),
          -1.57, PI, 2.094, 60.0),
    # Palm on the flange, as in HDT's description: its -y (where the fingers point) hangs down.
    Joint("palm_mount", "link7", "palm", (0, 0, -0.035), (HALF_PI, 0, PI)),
]

HAND_JOINTS: list[Joint] = [
    Joint("thumb_base", "palm", "thumb_base_link", (0, -0.05039, 0.01529), (0, 0, 0),
          (0, -1, 0), -1.5708, 1.5708, 4.19, 10.0),
    Joint("thumb_prox", "thumb_base_link", "thumb_prox_link", (0.00214, -0.02759, 0.057),
          (0, 0, 0), (1, 0, 0), -0.1, 2.1, 4.19, 10.0),
    Joint("index_prox", "palm", "index_prox_link", (0, -0.16325, 0.02701), (0, 0, 0),
          (0, 0, 1), -0.1, 2.3, 4.19, 10.0),
    Joint("middle_prox", "palm", "middle_prox_link", (0, -0.16325, -0.02701), (0, 0, 0),
          (0, 0, 1), -0.1, 2.3, 4.19, 10.0),
    # The tool frame the IK drives: between the knuckles, z along the fingers, x out of the
    # palm's back (as the study's initial end-effector orientation implies).
    Joint("tool_mount", "palm", "tool_frame", (0, -0.16325, 0), (HALF_PI, 0, 0)),
]

# Finger middle and distal segments are rigid: one box each from the knuckle outwards.
FINGER_LENGTH_M = 0.07


def build_links() -> dict[str, Link]:
    joints = ARM_JOINTS + HAND_JOINTS
    links: dict[str, Link] = {"base_link": Link("base_link")}
    for j in joints:
        links.setdefault(j.child, Link(j.child))
        links.setdefault(j.parent, Link(j.parent))

    # Pedestal at the top of the arm.
    links["base_link"].visuals.append(
        cylinder_between(np.array([0, 0, 0.0]), np.array([0, 0, 0.16]), 0.06, GREY)
    )
    # A tube from each link's origin to every child joint's origin along the arm.
    for j in ARM_JOINTS:
        offset = np.asarray(j.xyz, dtype=float)
        # The wrist's 60 N m actuators are smaller than the shoulder's and elbow's.
        wrist = j.effort < 100.0
        radius, length = (0.035, 0.06) if wrist else (0.045, 0.07)
        if np.linalg.norm(offset) > 1e-6:
            # The tube ends where the next joint's housing begins (inside it, it would be
            # hidden, and as collision geometry it would stick out past the housing).
            direction = offset / np.linalg.norm(offset)
            along = j.axis is not None and abs(float(np.dot(j.axis, direction))) > 0.9
            inset = (length / 2 if along else radius) if j.axis is not None else 0.0
            links[j.parent].visuals.append(
                cylinder_between(np.zeros(3), offset - direction * inset,
                                 0.03 if wrist else 0.035, GREY)
            )
        if j.axis is not None:
            links[j.child].visuals.append(joint_housing(j.axis, radius, length))

    # Palm: a flat block reaching from the wrist to the knuckles (fingers point along -y).
    links["palm"].visuals.append(box_at((0, -0.085, 0), (0.05, 0.16, 0.09), ORANGE))
    for name in ("index_prox_link", "middle_prox_link"):
        links[name].visuals.append(
            box_at((0, -FINGER_LENGTH_M / 2, 0), (0.022, FINGER_LENGTH_M, 0.02), ORANGE)
        )
    links["thumb_base_link"].visuals.append(
        cylinder_between(np.zeros(3), np.array([0.00214, -0.02759, 0.057]), 0.012, ORANGE)
    )
    links["thumb_prox_link"].visuals.append(
        box_at((0, -0.02, 0.03), (0.02, 0.02, 0.06), ORANGE)
    )
    return links


def as_collision(visual: str) -> str:
    """The same geometry as a collision element (no material)."""
    lines = [ln for ln in visual.splitlines() if "<material" not in ln]
    return "\n".join(lines).replace("<visual>", "<collision>").replace("</visual>",
                                                                       "</collision>")


def inertial(mass_kg: float) -> str:
    i = mass_kg * 1e-3
    return (
        f'    <inertial>\n      <mass value="{mass_kg:g}"/>\n      <origin xyz="0 0 0"/>\n'
        f'      <inertia ixx="{i:g}" iyy="{i:g}" izz="{i:g}" ixy="0" ixz="0" iyz="0"/>\n'
        f"    </inertial>"
    )


def urdf_text() -> str:
    links = build_links()
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by make_urdf.py (the facts: docs/robots.md); do not edit by hand. -->",
        '<robot name="hdt_adroit">',
        f'  <material name="{GREY}"><color rgba="0.62 0.64 0.67 1"/></material>',
        f'  <material name="{DARK}"><color rgba="0.18 0.19 0.21 1"/></material>',
        f'  <material name="{ORANGE}"><color rgba="0.95 0.55 0.15 1"/></material>',
    ]
    for link in links.values():
        # Collision geometry is the visual geometry (cylinders and boxes, which coal's
        # distance queries handle exactly, no meshes to approximate).
        body = list(link.visuals) + [as_collision(v) for v in link.visuals]
        if link.name != "base_link" and link.name != "tool_frame":
            body.append(inertial(0.5))
        if body:
            out.append(f'  <link name="{link.name}">')
            out.extend(body)
            out.append("  </link>")
        else:
            out.append(f'  <link name="{link.name}"/>')
    for j in ARM_JOINTS + HAND_JOINTS:
        kind = "fixed" if j.axis is None else "revolute"
        out.append(f'  <joint name="{j.name}" type="{kind}">')
        out.append(f'    <parent link="{j.parent}"/>')
        out.append(f'    <child link="{j.child}"/>')
        out.append(f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>')
        if j.axis is not None:
            out.append(f'    <axis xyz="{_fmt(j.axis)}"/>')
            out.append(
                f'    <limit lower="{j.lower_rad:.6g}" upper="{j.upper_rad:.6g}" '
                f'velocity="{j.velocity_rad_s:g}" effort="{j.effort:g}"/>'
            )
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


URDF_PATH = Path(__file__).with_name("hdt_adroit.urdf")

if __name__ == "__main__":
    URDF_PATH.write_text(urdf_text())
    print(f"wrote {URDF_PATH}")
