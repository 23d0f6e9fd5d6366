"""Per-robot settings (``robot.toml`` next to each URDF) and the loaded ``Robot``.

A settings file names the URDF, the base and tip frames, the arm joints, the initial pose
(as joint angles, or as a pose with an IK seed), the hand-to-robot axis map, how the
operator's fingers drive the robot's hand, and the keep-out volumes around the arm (the
vehicle it is mounted on) with any link pairs the collision check should skip. Any other
arm works from ``--urdf`` alone: the chain runs from the root to the last link, the initial
pose is the middle of the limits.
"""

from __future__ import annotations

import contextlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import coal
import numpy as np
import pinocchio as pin

from console.params import SolveMode
from console.pipeline.collision import CollisionChecker, KeepOutBox
from console.pipeline.ik import IKSolver
from console.pipeline.kinematics import ArmKinematics
from console.pipeline.mapping import AxisMap, turns_followed
from console.pipeline.trial import Buoy, TrialSpec
from console.robots.paths import ROBOT_DESCRIPTION_DIR, example_robot_data_dir, resolve_urdf
from console.ros.commands import Ros2Choices, ros2_choices_from_table

SETTINGS_NAME = "robot.toml"
HDT_ROLES = ("thumb_base", "thumb_prox", "index_prox", "middle_prox")
# An arm whose settings give no acceleration limit: a cautious one. No jerk limit: full
# acceleration in this long.
DEFAULT_MAX_ACCELERATION_RAD_S2 = 5.0
JERK_RISE_S = 0.05


@dataclass(frozen=True)
class HandSettings:
    """How the operator's fingers drive the robot's hand.

    kind "hdt": roles (thumb_base, thumb_prox, index_prox, middle_prox) -> joint names,
    computed with the study's finger formulas. kind "gripper": joints driven together by
    the grab strength from ``open`` to ``closed``. kind "none": no hand.
    """

    kind: str = "none"
    roles: dict[str, str] = field(default_factory=dict)
    gripper_joints: tuple[str, ...] = ()
    open_value: float = 0.0
    closed_value: float = 0.0

    @property
    def joint_names(self) -> tuple[str, ...]:
        if self.kind == "hdt":
            return tuple(self.roles[r] for r in HDT_ROLES if r in self.roles)
        return self.gripper_joints


@dataclass(frozen=True)
class RobotSettings:
    name: str
    urdf: Path
    base_frame: str | None
    tip_frame: str
    arm_joints: tuple[str, ...]
    initial_joints: tuple[float, ...] | None = None
    initial_xyz: tuple[float, float, float] | None = None
    initial_rpy: tuple[float, float, float] | None = None
    initial_seed: tuple[float, ...] | None = None
    axis_map: AxisMap = field(default_factory=AxisMap)
    hand: HandSettings = field(default_factory=HandSettings)
    keep_out: tuple[KeepOutBox, ...] = ()
    ignore_pairs: tuple[tuple[str, str], ...] = ()
    trial: TrialSpec | None = None  # the buoys of the study's trial, base frame
    camera: CameraMount | None = None  # the vehicle's camera on the arm's workspace
    # Arm joints' acceleration (rad/s^2) and jerk (rad/s^3) limits: one number for all,
    # or one per joint; None: DEFAULT_MAX_ACCELERATION_RAD_S2, jerk from JERK_RISE_S.
    max_acceleration: tuple[float, ...] | None = None
    max_jerk: tuple[float, ...] | None = None
    description: str = ""
    settings_path: Path | None = None
    # How its ROS 2 driver takes commands (the [ros2] table); the command line goes on top.
    ros2: Ros2Choices = field(default_factory=Ros2Choices)
    # [ik] priority: "pose" (position and orientation alike) or "position" (the position
    # met, the orientation as far as the arm allows); None: "position" for an arm of
    # fewer than six joints, "pose" otherwise.
    ik_priority: str | None = None


def _tuple(v: Any, n: int | None, what: str) -> tuple[float, ...]:
    if not isinstance(v, list) or (n is not None and len(v) != n):
        raise ValueError(f"{what} must be a list of {n or 'N'} numbers")
    out = tuple(float(x) for x in v)
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"{what} must be finite")
    return out


def _vec3(v: Any, what: str) -> tuple[float, float, float]:
    x, y, z = _tuple(v, 3, what)
    return (x, y, z)


def _keep_out(data: dict[str, Any]) -> tuple[KeepOutBox, ...]:
    boxes = []
    for i, box in enumerate(data.get("keep_out", [])):
        try:
            boxes.append(KeepOutBox(
                name=str(box["name"]),
                centre_m=_vec3(box["centre"], f"keep_out[{i}].centre"),
                size_m=_vec3(box["size"], f"keep_out[{i}].size"),
                ignore_links=tuple(str(n) for n in box.get("ignore", ())),
            ))
        except KeyError as exc:
            raise ValueError(f"keep_out[{i}] needs {exc}") from exc
    return tuple(boxes)


def _ros2(data: dict[str, Any], path: Path) -> Ros2Choices:
    table = data.get("ros2", {})
    if not isinstance(table, dict):
        raise ValueError(f"{path}: ros2 must be a table ([ros2])")
    return ros2_choices_from_table(table, f"{path} [ros2]")


def _trial(data: dict[str, Any]) -> TrialSpec | None:
    t = data.get("trial")
    if t is None:
        return None
    try:
        radius = float(t["radius"])
        return TrialSpec(Buoy("left", _vec3(t["left"], "trial.left"), radius),
                         Buoy("right", _vec3(t["right"], "trial.right"), radius))
    except KeyError as exc:
        raise ValueError(f"trial needs {exc}") from exc


@dataclass(frozen=True)
class CameraMount:
    """A camera on the vehicle: where it is and what it looks at (base frame, m), its
    vertical field of view, and the size of its images."""

    position_m: tuple[float, float, float]
    look_at_m: tuple[float, float, float]
    fovy_deg: float = 60.0
    width: int = 320
    height: int = 240


def _camera(data: dict[str, Any]) -> CameraMount | None:
    c = data.get("camera")
    if c is None:
        return None
    try:
        mount = CameraMount(_vec3(c["position"], "camera.position"),
                            _vec3(c["look_at"], "camera.look_at"),
                            float(c.get("fovy_deg", 60.0)), int(c.get("width", 320)),
                            int(c.get("height", 240)))
    except KeyError as exc:
        raise ValueError(f"camera needs {exc}") from exc
    if not (5.0 <= mount.fovy_deg <= 170.0 and 32 <= mount.width <= 1920
            and 32 <= mount.height <= 1080):
        raise ValueError("camera: fovy_deg 5 to 170, width 32 to 1920, height 32 to 1080")
    if mount.position_m == mount.look_at_m:
        raise ValueError("camera: position and look_at must differ")
    return mount


def _limit(data: dict[str, Any], key: str) -> tuple[float, ...] | None:
    v = data.get("limits", {}).get(key)
    if v is None:
        return None
    out = _tuple(v if isinstance(v, list) else [v], None, f"limits.{key}")
    if not all(x > 0 for x in out):
        raise ValueError(f"limits.{key} must be > 0")
    return out


IK_PRIORITIES = ("pose", "position")


def _ik_priority(data: dict[str, Any]) -> str | None:
    ik = data.get("ik", {})
    if not isinstance(ik, dict) or set(ik) - {"priority"}:
        raise ValueError("ik takes one key, priority")
    priority = ik.get("priority")
    if priority is not None and priority not in IK_PRIORITIES:
        raise ValueError(f"ik.priority must be pose or position, not {priority!r}")
    return priority


def _ignore_pairs(data: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    pairs = data.get("collision", {}).get("ignore_pairs", [])
    if not all(isinstance(p, list) and len(p) == 2 for p in pairs):
        raise ValueError("collision.ignore_pairs must be a list of [link, link] pairs")
    return tuple((str(a), str(b)) for a, b in pairs)


def settings_from_toml(path: Path, urdf_override: Path | None = None) -> RobotSettings:
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    try:
        initial = data.get("initial", {})
        mapping = data.get("mapping", {})
        hand = data.get("hand", {"kind": "none"})
        kind = hand.get("kind", "none")
        if kind not in ("none", "hdt", "gripper"):
            raise ValueError(f"hand.kind must be none, hdt or gripper, not {kind!r}")
        hand_settings = HandSettings(
            kind=kind,
            roles={r: hand[r] for r in HDT_ROLES if r in hand} if kind == "hdt" else {},
            gripper_joints=tuple(hand.get("joints", ())) if kind == "gripper" else (),
            open_value=float(hand.get("open", 0.0)),
            closed_value=float(hand.get("closed", 0.0)),
        )
        axis_map = AxisMap(
            position_from=tuple(mapping.get("position_from", AxisMap.position_from)),
            position_sign=_vec3(mapping.get("position_sign", list(AxisMap.position_sign)),
                                "mapping.position_sign"),
            rotation_from=tuple(mapping.get("rotation_from", AxisMap.rotation_from)),
            rotation_sign=_vec3(mapping.get("rotation_sign", list(AxisMap.rotation_sign)),
                                "mapping.rotation_sign"),
        )
        return RobotSettings(
            name=str(data["name"]),
            urdf=urdf_override or resolve_urdf(str(data["urdf"]), path.parent),
            base_frame=data.get("base_frame"),
            tip_frame=str(data["tip_frame"]),
            arm_joints=tuple(data["arm_joints"]),
            initial_joints=_tuple(initial["joints"], None, "initial.joints")
            if "joints" in initial else None,
            initial_xyz=_vec3(initial["xyz"], "initial.xyz") if "xyz" in initial else None,
            initial_rpy=_vec3(initial["rpy"], "initial.rpy") if "rpy" in initial else None,
            initial_seed=_tuple(initial["seed"], None, "initial.seed")
            if "seed" in initial else None,
            axis_map=axis_map,
            hand=hand_settings,
            keep_out=_keep_out(data),
            ignore_pairs=_ignore_pairs(data),
            trial=_trial(data),
            camera=_camera(data),
            max_acceleration=_limit(data, "max_acceleration"),
            max_jerk=_limit(data, "max_jerk"),
            description=str(data.get("description", "")),
            settings_path=path,
            ros2=_ros2(data, path),
            ik_priority=_ik_priority(data),
        )
    except KeyError as exc:
        raise ValueError(f"{path}: missing setting {exc}") from exc


def settings_for_bare_urdf(urdf: Path) -> RobotSettings:
    """Settings inferred from a URDF alone: root to the deepest link, middle of limits."""
    model = pin.buildModelFromUrdf(str(urdf))
    if model.njoints < 2:
        raise ValueError(f"{urdf}: no movable joints")
    # The tip: the body frame furthest down the kinematic tree.
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    bodies = [f for f in model.frames if f.type == pin.FrameType.BODY]
    tip = max(bodies, key=lambda f: (depth[f.parentJoint], f.name))
    chain: list[str] = []
    j = tip.parentJoint
    while j > 0:
        chain.append(model.names[j])
        j = model.parents[j]
    return RobotSettings(
        name=urdf.stem, urdf=urdf, base_frame=None, tip_frame=tip.name,
        arm_joints=tuple(reversed(chain)),
    )


@dataclass
class Robot:
    """A loaded robot: settings, the full model, the arm chain and where it starts."""

    settings: RobotSettings
    full_model: pin.Model
    kinematics: ArmKinematics
    initial_joints: np.ndarray  # arm joints, kinematics order
    initial_pose: pin.SE3  # tip in base frame
    hand_names: tuple[str, ...]
    hand_lower: np.ndarray
    hand_upper: np.ndarray
    hand_max_velocity: np.ndarray
    hand_initial: np.ndarray
    collision: CollisionChecker
    max_acceleration: np.ndarray  # arm joints, rad/s^2
    max_jerk: np.ndarray  # arm joints, rad/s^3

    @property
    def name(self) -> str:
        return self.settings.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Every commanded joint: the arm (chain order) then the hand."""
        return self.kinematics.names + self.hand_names

    def follows(self) -> str:
        """What of the hand the arm follows, in the operator's words ("" for an arm that
        follows the whole pose): for one that puts position first, the position and the
        hand's turns it can make at its initial pose with the tool point still."""
        if not self.kinematics.position_first:
            return ""
        turns = turns_followed(self.kinematics.turns_in_place(self.initial_joints),
                               self.settings.axis_map)
        said = " and ".join([t.split(" (")[0] for t in turns]) if turns else ""
        return (f"This arm has {self.kinematics.n} joints: it follows the hand's position"
                + (f" and its {said}" if said else "") + "; other turns of the hand it "
                "follows as far as it can.")


def _joint_limits(model: pin.Model, name: str) -> tuple[float, float, float]:
    j = model.joints[model.getJointId(name)]
    if j.nq != 1:
        raise ValueError(f"hand joint {name!r} must be a 1-DoF revolute or prismatic joint")
    v = float(model.velocityLimit[j.idx_v])
    return (float(model.lowerPositionLimit[j.idx_q]), float(model.upperPositionLimit[j.idx_q]),
            v if v > 0 else 1.0)


def load_collision_geometry(full_model: pin.Model, urdf: Path) -> pin.GeometryModel:
    """The URDF's collision elements; meshes replaced by their convex hulls (GJK on a hull
    takes microseconds, on the mesh itself a hundred times longer)."""
    package_dirs = []
    with contextlib.suppress(FileNotFoundError):  # only erd's URDFs need it
        package_dirs.append(str(example_robot_data_dir().parent))
    geometry = pin.buildGeomFromUrdf(full_model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=package_dirs)
    for obj in geometry.geometryObjects:
        shape = obj.geometry
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexHull(True, "Qt")
            obj.geometry = shape.convex
    return geometry


def build_robot(settings: RobotSettings) -> Robot:
    if not settings.urdf.is_file():
        raise FileNotFoundError(f"URDF not found: {settings.urdf}")
    full = pin.buildModelFromUrdf(str(settings.urdf))
    kin = ArmKinematics(full, list(settings.arm_joints), settings.tip_frame, settings.base_frame,
                        position_first=None if settings.ik_priority is None
                        else settings.ik_priority == "position")
    if settings.initial_joints is not None:
        q0 = np.array(settings.initial_joints, dtype=float)
        if q0.shape != (kin.n,):
            raise ValueError(f"initial.joints needs {kin.n} values, got {q0.size}")
        if np.any(q0 < kin.lower - 1e-9) or np.any(q0 > kin.upper + 1e-9):
            raise ValueError("initial.joints lies outside the joint limits")
    elif settings.initial_xyz is not None and settings.initial_rpy is not None:
        target = pin.SE3(pin.rpy.rpyToMatrix(*settings.initial_rpy),
                         np.array(settings.initial_xyz))
        seed = (np.array(settings.initial_seed) if settings.initial_seed is not None
                else kin.middle())
        # From the seed, the first attempt lands on the seed's branch; the generous budget
        # only matters if the machine stalls mid-solve.
        result = IKSolver(kin).solve(target, seed, mode=SolveMode.SPEED, budget_s=1.0,
                                     tolerance=1e-6)
        if result.q is None:
            raise ValueError(f"{settings.name}: the initial pose is not reachable")
        q0 = result.q
    else:
        q0 = kin.middle()
    hand_names = settings.hand.joint_names
    for n in hand_names:
        if not full.existJointName(n):
            raise ValueError(f"hand joint {n!r} not in the URDF")
    limits = [_joint_limits(full, n) for n in hand_names]
    lower = np.array([lim[0] for lim in limits])
    upper = np.array([lim[1] for lim in limits])
    if settings.hand.kind == "gripper":
        hand_initial = np.full(len(hand_names), settings.hand.open_value)
    else:
        hand_initial = np.clip(np.zeros(len(hand_names)), lower, upper)
    collision = CollisionChecker(
        full, load_collision_geometry(full, settings.urdf), kin.names + hand_names,
        kin.names, kin.root_M_base, settings.keep_out, settings.ignore_pairs,
        reference_configs=[np.concatenate([q0, hand_initial])],
    )
    def per_joint(values: tuple[float, ...] | None, default: np.ndarray, what: str) -> np.ndarray:
        if values is None:
            return default
        if len(values) == 1:
            return np.full(kin.n, values[0])
        if len(values) != kin.n:
            raise ValueError(f"limits.{what} needs 1 or {kin.n} values, got {len(values)}")
        return np.array(values)

    max_acceleration = per_joint(settings.max_acceleration,
                                 np.full(kin.n, DEFAULT_MAX_ACCELERATION_RAD_S2),
                                 "max_acceleration")
    max_jerk = per_joint(settings.max_jerk, max_acceleration / JERK_RISE_S, "max_jerk")
    return Robot(
        settings=settings, full_model=full, kinematics=kin, initial_joints=q0,
        initial_pose=kin.fk(q0), hand_names=hand_names, hand_lower=lower, hand_upper=upper,
        hand_max_velocity=np.array([lim[2] for lim in limits]), hand_initial=hand_initial,
        collision=collision, max_acceleration=max_acceleration, max_jerk=max_jerk,
    )


def available_robots() -> list[str]:
    return sorted(p.parent.name for p in ROBOT_DESCRIPTION_DIR.glob(f"*/{SETTINGS_NAME}"))


def check_urdf_file(urdf: Path) -> None:
    """FileNotFoundError or ValueError, with the reason, for what is not a readable URDF
    (before the C++ parser sees it, which would print its own lines and say less)."""
    if not urdf.is_file():
        raise FileNotFoundError(f"no such URDF file: {urdf}")
    try:
        root = ElementTree.parse(urdf).getroot()
    except (ElementTree.ParseError, OSError) as exc:
        raise ValueError(f"{urdf} is not a readable URDF: {exc}") from exc
    if root.tag != "robot":
        raise ValueError(f"{urdf} is not a URDF: its root element is <{root.tag}>, "
                         "not <robot>")


def load_robot(name: str = "hdt_adroit", urdf: Path | None = None,
               settings_file: Path | None = None) -> Robot:
    """By name (a folder of robot_description/), by settings file, or from a bare URDF."""
    if urdf is not None:
        check_urdf_file(urdf)
    if settings_file is not None:
        return build_robot(settings_from_toml(settings_file, urdf))
    if urdf is not None:
        beside = urdf.parent / SETTINGS_NAME
        settings = (settings_from_toml(beside, urdf) if beside.is_file()
                    else settings_for_bare_urdf(urdf))
        return build_robot(settings)
    path = ROBOT_DESCRIPTION_DIR / name / SETTINGS_NAME
    if not path.is_file():
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(available_robots())}")
    return build_robot(settings_from_toml(path))
