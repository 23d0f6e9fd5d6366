"""The IK's inner loop, compiled: damped-least-squares descents on a serial chain.

Pinocchio owns the model (the URDF, the reduction to the arm, the frames); this module
takes from it, once, each joint's placement in its parent and its motion axis, and the
tip frame's placement in the last joint (``SerialChain``), and runs the descents and their
restarts in machine code (numba, compiled once and cached beside this file). Driven
through Pinocchio's Python bindings, an iteration cost ~20 us, nearly all of it call
overhead; here ~1.5 us, so a time budget buys an order of magnitude more restarts. Tests
hold the kinematics to Pinocchio's and the error's Jacobian to finite differences; the
solver checks each solution's pose error with Pinocchio before returning it.

The chain, for joint angles q (revolute: rotation by q_k about a_k; prismatic: travel
q_k along a_k):

    T(q) = P_1 X_1(q_1) P_2 X_2(q_2) ... P_n X_n(q_n) P_tip

The error, in the tip frame, for a target (R*, p*) and the tip at (R, p):

    e_p = R^T (p* - p),    e_r = log3(R^T R*)

and with the tip-frame Jacobian J = [J_v; J_w] (Pinocchio's LOCAL convention) its
derivative is de/dq = -A, where

    A_p = J_v - [e_p]x J_w,    A_r = Jr^-1(e_r) (R^T R*)^T J_w

(Jr^-1: the inverse right Jacobian of SO(3)). At the solution e_r -> 0 and e_p equals
the translation part of Pinocchio's log6 to second order, so ``max |e_i| <= tol`` is the
same stopping test. The Levenberg-Marquardt step, with Sugihara's damping, is

    dq = A^T (A A^T + lambda I)^-1 e,    lambda = lambda_0 + e^T e / 2,

and a step that would cross a joint limit is recomputed without the joints that would
cross it (a revolute joint with a full turn of range or more wraps round instead).

Three tasks: ``POSE`` (all six errors alike), ``POSITION`` (e_p alone) and
``POSITION_FIRST``, for an arm that cannot take every orientation at a point (fewer than
six joints): the position is met, and the orientation as far as the joints left over
allow it, in the position's null space (task priority, Siciliano and Slotine 1991):

    dq_p = A_p^T (A_p A_p^T + lambda_p I)^-1 e_p,       N = I - V V^T
    dq   = dq_p + N (A_r N)^T ((A_r N)(A_r N)^T + lambda_r I)^-1 r,   r = e_r - A_r dq_p

with V the right singular vectors of J_v (the position Jacobian) that move the tool point,
and damped by lambda_r = lambda_floor + |(A_r N)^T r|^2 / 2: by what the joints left over
can still reduce, not by the whole orientation error (most of which they may never reach).

A descent of that task has converged when max |e_p| <= tol and the orientation has
stopped improving (the step's orientation part below ``tol``); its error is the
position's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

REVOLUTE = 0
PRISMATIC = 1

# What a descent solves for (see the module's docstring).
POSE = 0
POSITION = 1
POSITION_FIRST = 2
# The orientation step's damping floor: directions the leftover joints barely reach
# (the roll an arm cannot make) must not take huge steps.
LAMBDA_ORIENTATION = 1e-4
# Singular values of the position Jacobian below this share of the largest count as
# none: those joint motions leave the tool point where it is.
NULL_SPACE_RTOL = 1e-6
NULL_SPACE_ATOL = 1e-9  # m/rad: no joint moves the point less and counts (rounding's noise)


@dataclass(frozen=True)
class SerialChain:
    """A serial chain's constant geometry, as arrays the compiled loop reads."""

    kinds: np.ndarray  # (n,) int64: REVOLUTE or PRISMATIC
    axes: np.ndarray  # (n, 3): each joint's unit axis in its own frame
    place_R: np.ndarray  # (n, 3, 3): joint k's frame in joint k-1's (k = 0: the root)
    place_p: np.ndarray  # (n, 3)
    tip_R: np.ndarray  # (3, 3): the tip frame in the last joint's frame
    tip_p: np.ndarray  # (3,)


def serial_chain(model: pin.Model, tip_frame_id: int) -> SerialChain:
    """The chain root -> tip of a model whose joints all lie, in order, on that path.

    Raises ValueError for what the compiled loop cannot express: a joint off the path to
    the tip, or a joint that is neither revolute nor prismatic about one axis.
    """
    n = model.njoints - 1
    tip = model.frames[tip_frame_id]
    if n < 1:
        raise ValueError("the chain has no joints")
    if tip.parentJoint != n:
        raise ValueError(f"the tip frame {tip.name!r} does not hang from the last joint "
                         f"({model.names[n]!r})")
    for k in range(1, n + 1):
        if model.parents[k] != k - 1:
            raise ValueError(f"joint {model.names[k]!r} is not on the chain to the tip "
                             f"(its parent is {model.names[model.parents[k]]!r})")
    # Each joint's motion axis from its own Jacobian column (its motion subspace), so any
    # revolute or prismatic joint type Pinocchio has reads the same way.
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    kinds = np.empty(n, dtype=np.int64)
    axes = np.empty((n, 3))
    for k in range(1, n + 1):
        s = pin.getJointJacobian(model, data, k, pin.LOCAL)[:, model.joints[k].idx_v]
        linear, angular = s[:3], s[3:]
        if np.linalg.norm(linear) < 1e-9 and abs(np.linalg.norm(angular) - 1) < 1e-9:
            kinds[k - 1], axes[k - 1] = REVOLUTE, angular
        elif np.linalg.norm(angular) < 1e-9 and abs(np.linalg.norm(linear) - 1) < 1e-9:
            kinds[k - 1], axes[k - 1] = PRISMATIC, linear
        else:
            raise ValueError(f"joint {model.names[k]!r} is neither revolute nor prismatic")
    place = [model.jointPlacements[k] for k in range(1, n + 1)]
    return SerialChain(
        kinds=kinds,
        axes=np.ascontiguousarray(axes),
        place_R=np.ascontiguousarray([m.rotation for m in place]),
        place_p=np.ascontiguousarray([m.translation for m in place]),
        tip_R=np.ascontiguousarray(tip.placement.rotation),
        tip_p=np.ascontiguousarray(tip.placement.translation),
    )


# --- 3-vectors and 3x3 matrices, written out (numpy calls on 3x3 arrays cost more in
# dispatch than in arithmetic) ---


@njit(cache=True, nogil=True)
def _matmul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


@njit(cache=True, nogil=True)
def _matTmul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^T b."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]
    return out


@njit(cache=True, nogil=True)
def _matTvec3(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    for i in range(3):
        out[i] = a[0, i] * x[0] + a[1, i] * x[1] + a[2, i] * x[2]
    return out


@njit(cache=True, nogil=True)
def log3(r: np.ndarray) -> np.ndarray:
    """The rotation vector of a rotation matrix (Pinocchio's log3), accurate near 0 and pi."""
    c = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    v = np.empty(3)
    v[0] = r[2, 1] - r[1, 2]
    v[1] = r[0, 2] - r[2, 0]
    v[2] = r[1, 0] - r[0, 1]
    # |v| = 2 sin(theta): atan2 keeps theta accurate where acos(c) alone would not (near pi).
    theta = math.atan2(0.5 * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), c)
    if theta < 1e-6:
        return v * (0.5 * (1.0 + theta * theta / 6.0))
    if theta < math.pi - 1e-2:
        return v * (theta / (2.0 * math.sin(theta)))
    # Near a half turn the antisymmetric part vanishes; the symmetric part,
    # R + R^T = 2 c I + 2 (1 - c) a a^T, gives the axis, and v its sign.
    k = 0
    if r[1, 1] > r[k, k]:
        k = 1
    if r[2, 2] > r[k, k]:
        k = 2
    a = np.empty(3)
    ak = math.sqrt(max(0.0, (r[k, k] - c) / (1.0 - c)))
    for j in range(3):
        a[j] = ak if j == k else (r[j, k] + r[k, j]) / (2.0 * (1.0 - c) * ak)
    if a[0] * v[0] + a[1] * v[1] + a[2] * v[2] < 0.0:
        a = -a
    return a * theta


@njit(cache=True, nogil=True)
def _jr_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian of SO(3): I + [phi]x / 2 + (1/t^2 - cot(t/2) / (2 t)) [phi]x^2."""
    t = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    if t < 1e-4:
        b = 1.0 / 12.0 + t * t / 720.0
    else:
        b = 1.0 / (t * t) - math.cos(0.5 * t) / (2.0 * t * math.sin(0.5 * t))
    x, y, z = phi[0], phi[1], phi[2]
    out = np.empty((3, 3))
    # [phi]x^2 = phi phi^T - t^2 I
    out[0, 0] = 1.0 + b * (x * x - t * t)
    out[1, 1] = 1.0 + b * (y * y - t * t)
    out[2, 2] = 1.0 + b * (z * z - t * t)
    out[0, 1] = -0.5 * z + b * x * y
    out[1, 0] = 0.5 * z + b * x * y
    out[0, 2] = 0.5 * y + b * x * z
    out[2, 0] = -0.5 * y + b * x * z
    out[1, 2] = -0.5 * x + b * y * z
    out[2, 1] = 0.5 * x + b * y * z
    return out


@njit(cache=True, nogil=True)
def _fk_jacobian_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, jac, rot, pos,
                      w_all, p_all):
    """``fk_jacobian`` without allocating: the tip's rotation and position into ``rot``
    and ``pos``, each joint's world axis and origin into ``w_all`` and ``p_all``."""
    n = q.shape[0]
    for i in range(3):
        pos[i] = 0.0
        for j in range(3):
            rot[i, j] = 1.0 if i == j else 0.0
    for k in range(n):
        t = place_p[k]
        for i in range(3):
            pos[i] += rot[i, 0] * t[0] + rot[i, 1] * t[1] + rot[i, 2] * t[2]
        pr = place_R[k]
        for i in range(3):
            r0, r1, r2 = rot[i, 0], rot[i, 1], rot[i, 2]
            for j in range(3):
                rot[i, j] = r0 * pr[0, j] + r1 * pr[1, j] + r2 * pr[2, j]
        a = axes[k]
        wx = rot[0, 0] * a[0] + rot[0, 1] * a[1] + rot[0, 2] * a[2]
        wy = rot[1, 0] * a[0] + rot[1, 1] * a[1] + rot[1, 2] * a[2]
        wz = rot[2, 0] * a[0] + rot[2, 1] * a[1] + rot[2, 2] * a[2]
        w_all[k, 0], w_all[k, 1], w_all[k, 2] = wx, wy, wz
        p_all[k, 0], p_all[k, 1], p_all[k, 2] = pos[0], pos[1], pos[2]
        if kinds[k] == REVOLUTE:
            # R exp([a] q) = c R + s [w]x R + (1 - c) w a^T, with w = R a: column by column.
            c, s_ = math.cos(q[k]), math.sin(q[k])
            v = 1.0 - c
            for j in range(3):
                x, y, z = rot[0, j], rot[1, j], rot[2, j]
                rot[0, j] = c * x + s_ * (wy * z - wz * y) + v * wx * a[j]
                rot[1, j] = c * y + s_ * (wz * x - wx * z) + v * wy * a[j]
                rot[2, j] = c * z + s_ * (wx * y - wy * x) + v * wz * a[j]
        else:
            pos[0] += wx * q[k]
            pos[1] += wy * q[k]
            pos[2] += wz * q[k]
    for i in range(3):
        pos[i] += rot[i, 0] * tip_p[0] + rot[i, 1] * tip_p[1] + rot[i, 2] * tip_p[2]
    for i in range(3):
        r0, r1, r2 = rot[i, 0], rot[i, 1], rot[i, 2]
        for j in range(3):
            rot[i, j] = r0 * tip_R[0, j] + r1 * tip_R[1, j] + r2 * tip_R[2, j]
    for k in range(n):
        wx, wy, wz = w_all[k, 0], w_all[k, 1], w_all[k, 2]
        if kinds[k] == REVOLUTE:
            dx, dy, dz = pos[0] - p_all[k, 0], pos[1] - p_all[k, 1], pos[2] - p_all[k, 2]
            lx, ly, lz = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
            for i in range(3):
                jac[i, k] = rot[0, i] * lx + rot[1, i] * ly + rot[2, i] * lz
                jac[3 + i, k] = rot[0, i] * wx + rot[1, i] * wy + rot[2, i] * wz
        else:
            for i in range(3):
                jac[i, k] = rot[0, i] * wx + rot[1, i] * wy + rot[2, i] * wz
                jac[3 + i, k] = 0.0


@njit(cache=True, nogil=True)
def fk_jacobian(q, kinds, axes, place_R, place_p, tip_R, tip_p, jac):
    """Tip rotation and position in the root frame; fills ``jac`` (6 x n) with the
    Jacobian in the tip frame, linear rows first (Pinocchio's LOCAL)."""
    n = q.shape[0]
    rot, pos = np.empty((3, 3)), np.empty(3)
    _fk_jacobian_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, jac, rot, pos,
                      np.empty((n, 3)), np.empty((n, 3)))
    return rot, pos


@njit(cache=True, nogil=True)
def _error_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, target_R, target_p,
                task, e, a, jac, rot, pos, w_all, p_all):
    n = q.shape[0]
    _fk_jacobian_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, jac, rot, pos,
                      w_all, p_all)
    ep = _matTvec3(rot, target_p - pos)
    e[0], e[1], e[2] = ep[0], ep[1], ep[2]
    for k in range(n):
        # J_v - e_p x J_w
        a[0, k] = jac[0, k] - (ep[1] * jac[5, k] - ep[2] * jac[4, k])
        a[1, k] = jac[1, k] - (ep[2] * jac[3, k] - ep[0] * jac[5, k])
        a[2, k] = jac[2, k] - (ep[0] * jac[4, k] - ep[1] * jac[3, k])
    if task != POSITION:
        r_err = _matTmul3(rot, target_R)
        er = log3(r_err)
        e[3], e[4], e[5] = er[0], er[1], er[2]
        m = _matmul3(_jr_inv(er), r_err.T)
        for k in range(n):
            for i in range(3):
                a[3 + i, k] = m[i, 0] * jac[3, k] + m[i, 1] * jac[4, k] + m[i, 2] * jac[5, k]


@njit(cache=True, nogil=True)
def pose_error_and_jacobian(q, kinds, axes, place_R, place_p, tip_R, tip_p,
                            target_R, target_p, position_only, e, a):
    """Fills ``e`` (3 or 6) with the error and ``a`` (same rows x n) with A = -de/dq."""
    n = q.shape[0]
    _error_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, target_R, target_p,
                POSITION if position_only else POSE, e, a, np.empty((6, n)),
                np.empty((3, 3)), np.empty(3), np.empty((n, 3)), np.empty((n, 3)))


@njit(cache=True, nogil=True)
def _dls_step(a, e, lam, free):
    """dq = A_f^T (A_f A_f^T + lam I)^-1 e over the joints marked free (Cholesky)."""
    m, n = a.shape
    h = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                if free[k]:
                    s += a[i, k] * a[j, k]
            h[i, j] = s
        h[i, i] += lam
    # In-place Cholesky, lower triangle; h is positive definite for lam > 0.
    for j in range(m):
        s = h[j, j]
        for k in range(j):
            s -= h[j, k] * h[j, k]
        if s <= 0.0:
            return np.zeros(n)
        d = math.sqrt(s)
        h[j, j] = d
        for i in range(j + 1, m):
            s = h[i, j]
            for k in range(j):
                s -= h[i, k] * h[j, k]
            h[i, j] = s / d
    y = np.empty(m)
    for i in range(m):
        s = e[i]
        for k in range(i):
            s -= h[i, k] * y[k]
        y[i] = s / h[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= h[k, i] * y[k]
        y[i] = s / h[i, i]
    dq = np.zeros(n)
    for k in range(n):
        if free[k]:
            s = 0.0
            for i in range(m):
                s += a[i, k] * y[i]
            dq[k] = s
    return dq


@njit(cache=True, nogil=True)
def _position_null_space(jac, free):
    """N = I - V V^T, V the right singular vectors of the position Jacobian (over the
    free joints) whose singular values matter: the joint motions that leave the tool
    point where it is. (A damped inverse would make a joint that barely moves the point
    look like one that does, and leave it no room to turn the tool.)"""
    n = jac.shape[1]
    jv = np.zeros((3, n))
    for k in range(n):
        if free[k]:
            for i in range(3):
                jv[i, k] = jac[i, k]
    _, s, vt = np.linalg.svd(jv)
    null = np.eye(n)
    floor = max(NULL_SPACE_RTOL * s[0], NULL_SPACE_ATOL)
    for i in range(s.shape[0]):
        if s[i] > floor:
            for j in range(n):
                for k in range(n):
                    null[j, k] -= vt[i, j] * vt[i, k]
    return null


@njit(cache=True, nogil=True)
def _prioritised_step(a, e, jac, lam_p, free):
    """The POSITION_FIRST step (module docstring) over the joints marked free: rows 0-2
    of ``a`` and ``e`` are the position's, 3-5 the orientation's. Returns the step and
    the largest joint motion of its orientation part."""
    n = a.shape[1]
    dq_p = _dls_step(a[:3], e[:3], lam_p, free)
    null = _position_null_space(jac, free)
    a_r = np.ascontiguousarray(a[3:])
    b = a_r @ null
    r = e[3:] - a_r @ dq_p
    # Damped by the part of the error the leftover joints can reduce (the gradient
    # B^T r), not by all of it: what no joint can reach would only slow the rest.
    gg = 0.0
    for k in range(n):
        if free[k]:
            g = b[0, k] * r[0] + b[1, k] * r[1] + b[2, k] * r[2]
            gg += g * g
    dq_r = null @ _dls_step(b, r, LAMBDA_ORIENTATION + 0.5 * gg, free)
    return dq_p + dq_r, np.abs(dq_r).max()


@njit(cache=True, nogil=True)
def _step(a, e, jac, lam, free, task):
    if task == POSITION_FIRST:
        return _prioritised_step(a, e, jac, lam, free)
    return _dls_step(a, e, lam, free), 0.0


@njit(cache=True, nogil=True)
def lm_descent(q0, lower, upper, wraps, kinds, axes, place_R, place_p, tip_R, tip_p,
               target_R, target_p, task, tol, max_iters, stall_ratio,
               stall_window, lambda_0):
    """One descent from q0 for ``task`` (POSE, POSITION or POSITION_FIRST). Returns (q,
    max |e_i| at q, iterations); for POSITION_FIRST the error is the position's.

    Stops at convergence (max |e_i| <= tol; for POSITION_FIRST the position's, with the
    orientation no longer improving), after max_iters, on a non-finite error, or when the
    error's e^T e (the position's, for POSITION_FIRST) has not shrunk by stall_ratio^2 over
    the last stall_window iterations (a local minimum, usually against a joint limit: a
    restart elsewhere is the better use of the time).
    """
    n = q0.shape[0]
    m = 3 if task == POSITION else 6
    judged = 3 if task == POSITION_FIRST else m  # the error rows convergence is judged on
    q = q0.copy()
    e = np.empty(m)
    a = np.empty((m, n))
    jac, rot, pos = np.empty((6, n)), np.empty((3, 3)), np.empty(3)
    w_all, p_all = np.empty((n, 3)), np.empty((n, 3))
    history = np.empty(max_iters)
    stall_sq = stall_ratio * stall_ratio
    all_free = np.ones(n, dtype=np.bool_)
    it = 0
    while it < max_iters:
        it += 1
        _error_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, target_R, target_p,
                    task, e, a, jac, rot, pos, w_all, p_all)
        ee = 0.0
        for i in range(judged):
            ee += e[i] * e[i]
        err = np.abs(e[:judged]).max()
        met = ee <= judged * tol * tol and err <= tol
        if met and task != POSITION_FIRST:
            return q, err, it - 1
        if not math.isfinite(ee):
            break
        lam = lambda_0 + 0.5 * ee
        dq, turning = _step(a, e, jac, lam, all_free, task)
        if task == POSITION_FIRST:
            # Joints the step would take past a limit go to the limit and no further; the
            # others' step is recomputed without them. (Dropped where they are, short of
            # the limit, they would look converged: the orientation's best may lie at it.)
            q_try = q + dq
            held = ((q_try < lower) | (q_try > upper)) & ~wraps
            if held.any():
                dq, turning = _step(a, e, jac, lam, ~held, task)
                for k in range(n):
                    if held[k]:
                        dq[k] = (lower[k] if q_try[k] < lower[k] else upper[k]) - q[k]
                        turning = max(turning, abs(dq[k]))
            if met and turning <= tol:  # the orientation can come no nearer from here
                return q, err, it - 1
        history[it - 1] = ee
        if not met and it > stall_window and ee > stall_sq * history[it - 1 - stall_window]:
            break
        if task == POSITION_FIRST:
            q = q + dq
            for k in range(n):
                if wraps[k] and (q[k] > upper[k] or q[k] < lower[k]):
                    q[k] -= math.copysign(2.0 * math.pi, q[k])
            q = np.minimum(np.maximum(q, lower), upper)
            continue
        q_new = q + dq
        out = (q_new > upper) | (q_new < lower)
        if out.any():
            for k in range(n):
                if out[k] and wraps[k]:
                    # The same place one turn round, inside the range.
                    q_new[k] -= math.copysign(2.0 * math.pi, q_new[k])
                    out[k] = q_new[k] > upper[k] or q_new[k] < lower[k]
            if out.any():
                # Drop the joints that would cross a limit; the others take up the motion.
                dq, turning = _step(a, e, jac, lam, ~out, task)
                q_new = q + dq
            q_new = np.minimum(np.maximum(q_new, lower), upper)
        q = q_new
    if task == POSITION_FIRST:
        # Out of iterations with the position met: the orientation is as near as it got.
        _error_into(q, kinds, axes, place_R, place_p, tip_R, tip_p, target_R, target_p,
                    task, e, a, jac, rot, pos, w_all, p_all)
    return q, np.abs(e[:judged]).max(), it


@njit(cache=True, nogil=True)
def lm_search(starts, lower, upper, wraps, kinds, axes, place_R, place_p, tip_R, tip_p,
              target_R, target_p, task, tol, max_iters, stall_ratio,
              stall_window, lambda_0, iteration_allowance):
    """Descents from starts[0], starts[1], ... until one converges, or until the
    iterations spent reach ``iteration_allowance`` (no new descent starts after that; one
    under way runs to its end). Compiled code cannot read the clock: the caller turns the
    time left into an allowance.

    Returns (index of the converged start or -1, its q or the closest q reached, its max
    |e_i|, iterations, descents run).
    """
    best_q = starts[0].copy()
    best_err = math.inf
    spent = 0
    for i in range(starts.shape[0]):
        if i > 0 and spent >= iteration_allowance:
            return -1, best_q, best_err, spent, i
        q, err, its = lm_descent(starts[i], lower, upper, wraps, kinds, axes, place_R,
                                 place_p, tip_R, tip_p, target_R, target_p, task,
                                 tol, max_iters, stall_ratio, stall_window, lambda_0)
        spent += its
        if err <= tol:
            return i, q, err, spent, i + 1
        if err < best_err:
            best_q, best_err = q, err
    return -1, best_q, best_err, spent, starts.shape[0]
