"""Self-collision and keep-out distances, and the guard every command passes (issue 6).

Geometry is the URDF's collision elements, loaded by Pinocchio into coal shapes (meshes
become their convex hulls, which GJK handles in microseconds), plus keep-out boxes in the
base frame (the vehicle the arm hangs from, volumes the operator adds). The clearance of a
configuration q is the smallest signed distance over the checked pairs,

    d(q) = min over (a, b) of dist(shape_a(q), shape_b(q))      (< 0: penetrating)

Pairs checked: robot links that are not adjacent in the tree (a joint's own bodies and its
parent's are always touching), not both in the hand (the palm and fingers close on each
other), not
both fixed to the base, and not already touching at the zero or the initial configuration
(the same "always in contact" rule MoveIt's set-up assistant applies); and every moving
link against every keep-out volume, except links the volume names (the links mounted on
it).

The guard, for a step from q to q' over dt with slow-down distance s and stop distance t:

    accept q'                          if d(q') >= s or d(q') >= d(q)   (clear, or moving away)
    else the approach a = d(q) - d(q') may be at most  a_max = (d(q) - t) dt / T
         (0 within HOLD_MARGIN_M of t):
         k = min(1, a_max / a),  q_k = q + k (q' - q)
    accept q_k                         if d(q_k) >= t
    else hold q

so inside the slow-down distance the approach speed is at most (d - t) / T (T =
APPROACH_TIME_S): the gap closes no faster than an exponential decay onto the stop
distance, steps that keep their distance go at full speed, and d(result) >= min(d(q), t):
no command takes the arm closer than the stop distance, or closer than it already is.
Steps are one control tick of the velocity limit (< 2 cm at the hand at 120 Hz), so checking
the end of each step leaves no room to pass through a shape.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

KEEP_OUT_PREFIX = "keep_out:"
# Inside the slow-down distance the gap d may close at (d - stop) / APPROACH_TIME_S at most.
APPROACH_TIME_S = 0.25
HOLD_MARGIN_M = 0.001


@dataclass(frozen=True)
class KeepOutBox:
    """An axis-aligned box in the base frame that no part of the arm may enter."""

    name: str
    centre_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    ignore_links: tuple[str, ...] = ()  # links mounted on or inside it
    added_by_operator: bool = False

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a keep-out volume needs a name")
        if len(self.centre_m) != 3 or len(self.size_m) != 3:
            raise ValueError(f"keep-out {self.name!r}: centre and size need 3 numbers each")
        if not all(math.isfinite(v) for v in (*self.centre_m, *self.size_m)):
            raise ValueError(f"keep-out {self.name!r}: centre and size must be finite")
        if min(self.size_m) <= 0:
            raise ValueError(f"keep-out {self.name!r}: every side must be > 0 m")


@dataclass(frozen=True)
class Clearance:
    """How close the arm is to touching anything, at one configuration."""

    distance_m: float  # smallest signed distance over the checked pairs; inf if none
    pair: tuple[str, str] | None  # the closest pair: link names, or a keep-out's name
    close: tuple[tuple[str, str, float], ...] = ()  # pairs within the reporting distance

    @property
    def close_links(self) -> frozenset[str]:
        """Robot links (not keep-out volumes) in any close pair."""
        return frozenset(n for a, b, _ in self.close for n in (a, b)
                         if not n.startswith(KEEP_OUT_PREFIX))

    def describe(self) -> str:
        if self.pair is None:
            return "nothing to hit"
        a, b = (n.removeprefix(KEEP_OUT_PREFIX) for n in self.pair)
        return f"{a} and {b} ({self.distance_m * 1000:.0f} mm apart)"


@dataclass(frozen=True)
class GuardedStep:
    q: np.ndarray  # the full command (arm then hand) the guard lets through
    clearance: Clearance  # at q
    scale: float  # fraction of the proposed step taken (1: all of it, 0: held)
    held: bool  # stopped short: the operator must move away


def _hand_joints(model: pin.Model, arm_joint_names: Sequence[str]) -> set[int]:
    """The hand: the last arm joint (whose body carries the palm) and every joint beyond
    it, commanded or not. Its parts touch each other by design (a grasp)."""
    arm = {model.getJointId(n) for n in arm_joint_names}
    last = max(arm, default=0)
    out = set()
    for j in range(1, model.njoints):
        k = j
        while k > 0 and k != last:
            k = model.parents[k]
        if k == last and k > 0:
            out.add(j)
    return out


class CollisionChecker:
    """Distances between the robot's links and to keep-out volumes, at commanded joints.

    Commands are in ``joint_names`` order (``Robot.joint_names``: arm chain, then hand);
    joints of the URDF that are not commanded stay at their neutral value.
    """

    def __init__(self, full_model: pin.Model, robot_geometry: pin.GeometryModel,
                 joint_names: Sequence[str], arm_joint_names: Sequence[str],
                 base_placement: pin.SE3, keep_out: Sequence[KeepOutBox] = (),
                 ignore_pairs: Sequence[tuple[str, str]] = (),
                 reference_configs: Sequence[np.ndarray] = (),
                 contact_threshold_m: float = 0.01) -> None:
        self.model = full_model
        self._data = full_model.createData()
        self._robot_geometry = robot_geometry
        self.base_placement = base_placement
        self.keep_out: tuple[KeepOutBox, ...] = tuple(keep_out)
        self.joint_names = tuple(joint_names)
        self._ignore_pairs = tuple(ignore_pairs)
        self._contact_threshold_m = contact_threshold_m
        self._reference_configs = tuple(np.asarray(q, dtype=float) for q in reference_configs)
        names = [b.name for b in keep_out]
        if len(set(names)) != len(names):
            raise ValueError("keep-out volumes need distinct names")
        # Where each commanded joint sits in the full model's configuration vector.
        self._slots: list[tuple[int, bool]] = []
        for name in joint_names:
            if not full_model.existJointName(name):
                raise ValueError(f"joint {name!r} not in the URDF")
            j = full_model.joints[full_model.getJointId(name)]
            self._slots.append((j.idx_q, j.nq == 2))
        self._q_full = pin.neutral(full_model)
        self._arm_names = tuple(arm_joint_names)
        hand_ids = _hand_joints(full_model, arm_joint_names)
        self.hand_joint_ids = frozenset(hand_ids)

        geometry = pin.GeometryModel()
        self.link_of: list[str] = []  # per geometry object: its link, or the volume's name
        for obj in robot_geometry.geometryObjects:
            geometry.addGeometryObject(pin.GeometryObject(obj))
            self.link_of.append(full_model.frames[obj.parentFrame].name)
        n_robot = len(self.link_of)
        for box in keep_out:
            placement = base_placement * pin.SE3(np.eye(3), np.array(box.centre_m, float))
            geometry.addGeometryObject(pin.GeometryObject(
                KEEP_OUT_PREFIX + box.name, 0, placement, coal.Box(*box.size_m)))
            self.link_of.append(KEEP_OUT_PREFIX + box.name)
        self.geometry = geometry

        joint_of = [obj.parentJoint for obj in robot_geometry.geometryObjects]
        parents = full_model.parents
        ignored = {frozenset(p) for p in ignore_pairs}
        candidates: list[tuple[int, int]] = []
        for a, b in itertools.combinations(range(n_robot), 2):
            ja, jb = joint_of[a], joint_of[b]
            if ja == jb or parents[ja] == jb or parents[jb] == ja:
                continue  # same body or adjacent bodies
            if ja in hand_ids and jb in hand_ids:
                continue
            if frozenset((self.link_of[a], self.link_of[b])) in ignored:
                continue
            candidates.append((a, b))
        for k, box in enumerate(keep_out):
            v = n_robot + k
            for a in range(n_robot):
                if joint_of[a] != 0 and self.link_of[a] not in box.ignore_links:
                    candidates.append((a, v))
        self.disabled_pairs = self._always_touching(candidates, n_robot)
        for a, b in candidates:
            if (a, b) not in self.disabled_pairs:
                geometry.addCollisionPair(pin.CollisionPair(a, b))
        self._gdata = pin.GeometryData(geometry)
        self.pairs: tuple[tuple[str, str], ...] = tuple(
            (self.link_of[p.first], self.link_of[p.second]) for p in geometry.collisionPairs)

    def _always_touching(self, candidates: list[tuple[int, int]],
                         n_robot: int) -> set[tuple[int, int]]:
        """Link pairs already within the contact threshold at the zero configuration or a
        reference one (the initial pose): touching by design, so never checked."""
        probe = pin.GeometryModel()
        for obj in self.geometry.geometryObjects:
            probe.addGeometryObject(pin.GeometryObject(obj))
        robot_pairs = [(a, b) for a, b in candidates if b < n_robot]
        for a, b in robot_pairs:
            probe.addCollisionPair(pin.CollisionPair(a, b))
        if not robot_pairs:
            return set()
        pdata = pin.GeometryData(probe)
        touching: set[tuple[int, int]] = set()
        for q in (pin.neutral(self.model), *(self.full_config(r) for r in
                                             self._reference_configs)):
            pin.computeDistances(self.model, self._data, probe, pdata, q)
            for k, (a, b) in enumerate(robot_pairs):
                if pdata.distanceResults[k].min_distance < self._contact_threshold_m:
                    touching.add((a, b))
        return touching

    @property
    def robot_geometry(self) -> pin.GeometryModel:
        """The robot's own collision shapes (no keep-out volumes)."""
        return self._robot_geometry

    def with_keep_out(self, keep_out: Sequence[KeepOutBox]) -> CollisionChecker:
        """A checker for the same robot with a different set of keep-out volumes."""
        return CollisionChecker(
            self.model, self._robot_geometry, self.joint_names, self._arm_names,
            self.base_placement, keep_out, self._ignore_pairs, self._reference_configs,
            self._contact_threshold_m,
        )

    def full_config(self, q: np.ndarray) -> np.ndarray:
        """The full model's configuration for a command (arm then hand)."""
        out: np.ndarray = self._q_full.copy()
        for (idx, continuous), value in zip(self._slots, q, strict=True):
            if continuous:
                out[idx], out[idx + 1] = math.cos(value), math.sin(value)
            else:
                out[idx] = value
        return out

    def clearance(self, q: np.ndarray, report_within_m: float = 0.0) -> Clearance:
        """The smallest distance at command q, and every pair closer than report_within_m."""
        if not self.pairs:
            return Clearance(math.inf, None)
        results = self._gdata.distanceResults
        k = pin.computeDistances(self.model, self._data, self.geometry, self._gdata,
                                 self.full_config(q))
        d_min = float(results[k].min_distance)
        close: tuple[tuple[str, str, float], ...] = ()
        if d_min < report_within_m:
            close = tuple(
                (a, b, float(r.min_distance))
                for (a, b), r in zip(self.pairs, results, strict=True)
                if r.min_distance < report_within_m
            )
        return Clearance(d_min, self.pairs[k], close)

    def guard(self, q_now: np.ndarray, clearance_now: Clearance, q_next: np.ndarray,
              dt_s: float, slow_m: float, stop_m: float) -> GuardedStep:
        """Let a step through, shorten it, or hold (see the module docstring)."""
        proposed = self.clearance(q_next, slow_m)
        d_now = clearance_now.distance_m
        if proposed.distance_m >= slow_m or proposed.distance_m >= d_now:
            return GuardedStep(q_next, proposed, 1.0, False)
        margin_m = d_now - stop_m
        # The decay would creep on for ever: within HOLD_MARGIN_M of the stop, stop.
        allowed_m = margin_m * dt_s / APPROACH_TIME_S if margin_m > HOLD_MARGIN_M else 0.0
        k = min(1.0, allowed_m / (d_now - proposed.distance_m))
        if k >= 1.0 and proposed.distance_m >= stop_m:
            return GuardedStep(q_next, proposed, 1.0, False)
        if k > 0.0:
            q_k = q_now + k * (q_next - q_now)
            shortened = self.clearance(q_k, slow_m)
            if shortened.distance_m >= stop_m:
                return GuardedStep(q_k, shortened, k, False)
        # Report the pairs that stopped the step, not the (clear) pairs where it holds.
        return GuardedStep(q_now.copy(), Clearance(clearance_now.distance_m,
                                                   proposed.pair, proposed.close), 0.0, True)
