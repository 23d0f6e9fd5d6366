"""Leap Motion WebSocket protocol v6 frames -> ``HandFrame``.

Takes both older services' frames (with ``stabilizedPalmPosition``, ``interactionBox``,
``r``/``s``/``t``) and newer ones (with ``carpPosition``, ``btipPosition``, ``bases``,
``wrist``, ``elbow``). ``parse_hands`` gives every hand of a frame (a frame with any bad
hand in it is refused whole); ``parse_frame`` the operating hand of a frame on its own
(the control path chooses across frames, ``pipeline.hand_select``). What cannot be used
gives a ``Rejection`` with a short machine-readable reason and a sentence for the
operator; nothing here raises on bad input.

A frame's cost is bounded before it is read: a real v6 frame is a few kilobytes with one
or two hands (the bundled recordings: 3.5-6.7 kB); one over ``MAX_FRAME_BYTES``, with more
than ``MAX_HANDS`` hands or ``MAX_POINTABLES`` fingers, is refused by its reason before
any hand in it is parsed. A live source parses its frames on its own thread
(``ParsedFrame``), so that the control thread only picks the operating hand.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from console.pipeline.hand import FINGER_NAMES, Finger, HandFrame

MM_TO_M = 1e-3
# Leap's tracking range is 25-600 mm; a palm reported further than this is not a hand.
MAX_RANGE_M = 1.5
MAX_FRAME_BYTES = 64 * 1024  # ten times the largest real frame
MAX_HANDS = 4  # the Leap tracks two; a frame with more is not a tracker's
MAX_POINTABLES = 8 * MAX_HANDS  # five fingers a hand, and a tool or two


@dataclass(frozen=True)
class Rejection:
    reason: str  # short key, counted per reason
    detail: str  # what the operator or developer reads


ParseResult = HandFrame | Rejection


@dataclass(frozen=True)
class ParsedFrame:
    """A frame as it came (what the recording keeps) and what ``parse_hands`` made of
    it, parsed on the source's own thread."""

    raw: str
    hands: tuple[HandFrame, ...] | Rejection

    @classmethod
    def of(cls, raw: str) -> ParsedFrame:
        return cls(raw, parse_hands(raw))


class _Bad(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


def _vec3(obj: dict[str, Any], key: str, where: str) -> np.ndarray:
    if key not in obj:
        raise _Bad("missing_field", f"{where} has no {key!r}")
    v = obj[key]
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise _Bad("bad_field", f"{where}.{key} is not a 3-vector")
    try:
        out = np.array([float(x) for x in v], dtype=float)
    except (TypeError, ValueError):
        raise _Bad("bad_field", f"{where}.{key} has a non-number") from None
    if not np.all(np.isfinite(out)):
        raise _Bad("non_finite", f"{where}.{key} is not finite")
    return out


def _unit(v: np.ndarray, where: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-6:
        raise _Bad("bad_field", f"{where} is a zero vector")
    return v / n


def _number(obj: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in obj:
        if default is None:
            raise _Bad("missing_field", f"{where} has no {key!r}")
        return default
    try:
        x = float(obj[key])
    except (TypeError, ValueError):
        raise _Bad("bad_field", f"{where}.{key} is not a number") from None
    if not math.isfinite(x):
        raise _Bad("non_finite", f"{where}.{key} is not finite")
    return x


def _finger(p: dict[str, Any], direction: np.ndarray) -> Finger:
    kind = p.get("type")
    if not isinstance(kind, int) or not 0 <= kind <= 4:
        raise _Bad("bad_field", "pointable has no finger type 0..4")
    where = f"finger {FINGER_NAMES[kind]}"
    mcp = _vec3(p, "mcpPosition", where) * MM_TO_M
    pip = _vec3(p, "pipPosition", where) * MM_TO_M
    dip = _vec3(p, "dipPosition", where) * MM_TO_M
    tip = _vec3(p, "tipPosition", where) * MM_TO_M
    if "carpPosition" in p:
        carp = _vec3(p, "carpPosition", where) * MM_TO_M
    else:
        # Older services do not send the metacarpal base: put it back from the knuckle
        # along the hand direction, at a typical metacarpal length.
        carp = mcp - direction * 0.06
    joints = np.stack([carp, mcp, pip, dip, tip])
    return Finger(FINGER_NAMES[kind], joints, bool(p.get("extended", True)))


def _decoded(frame: Any) -> Any:
    if isinstance(frame, bytes | bytearray | str) and len(frame) > MAX_FRAME_BYTES:
        raise _Bad("frame_too_large", f"a frame of {len(frame)} bytes (a real one is a few "
                   f"kilobytes; at most {MAX_FRAME_BYTES} are read)")
    if isinstance(frame, bytes | bytearray):
        frame = frame.decode("utf-8")
    if isinstance(frame, str):
        try:
            frame = json.loads(frame)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise _Bad("malformed_json", f"not JSON: {exc}") from None
    return frame


def parse_hands(frame: Any) -> tuple[HandFrame, ...] | Rejection:
    """Every hand of one v6 frame (JSON text, bytes, an already-decoded dict, or a
    ``ParsedFrame``, whose hands were parsed already)."""
    if isinstance(frame, ParsedFrame):
        return frame.hands
    try:
        return _parse_dict(_decoded(frame))
    except _Bad as bad:
        return Rejection(bad.reason, bad.detail)
    except (UnicodeDecodeError, RecursionError) as exc:
        return Rejection("malformed_json", f"undecodable frame: {exc}")


def parse_frame(frame: Any, operating_hand: str = "right") -> ParseResult:
    """The operating hand of one frame, on its own (other hands are ignored), read as a
    right hand (``HandFrame.as_right_hand``). Two hands of the operating kind: refused,
    since one frame cannot tell which one the operator is."""
    hands = parse_hands(frame)
    if isinstance(hands, Rejection):
        return hands
    mine = [h for h in hands if h.kind == operating_hand]
    if not mine:
        return no_operating_hand(operating_hand)
    if len(mine) > 1:
        return Rejection(f"two_{operating_hand}_hands", f"two {operating_hand} hands in view")
    return mine[0].as_right_hand() if operating_hand == "left" else mine[0]


def no_operating_hand(operating_hand: str) -> Rejection:
    other = "left" if operating_hand == "right" else "right"
    return Rejection(f"no_{operating_hand}_hand",
                     f"no {operating_hand} hand in view (only a {other} one): use your "
                     f"{operating_hand} hand, or set the operating hand")


def _parse_dict(frame: Any) -> tuple[HandFrame, ...]:
    if not isinstance(frame, dict):
        raise _Bad("malformed_frame", "frame is not a JSON object")
    if "hands" not in frame:
        if "serviceVersion" in frame or "event" in frame:
            raise _Bad("service_message", "service message, not a frame")
        raise _Bad("missing_field", "frame has no 'hands'")
    timestamp_us = _number(frame, "timestamp", "frame")
    hands = frame["hands"]
    if not isinstance(hands, list):
        raise _Bad("bad_field", "frame.hands is not a list")
    if not hands:
        raise _Bad("no_hand", "no hand in view")
    if len(hands) > MAX_HANDS:
        raise _Bad("too_many_hands", f"{len(hands)} hands in one frame (a tracker sees two)")
    pointables = frame.get("pointables", [])
    if not isinstance(pointables, list):
        raise _Bad("bad_field", "frame.pointables is not a list")
    if len(pointables) > MAX_POINTABLES:
        raise _Bad("too_many_fingers", f"{len(pointables)} fingers in one frame")
    frame_id = int(_number(frame, "id", "frame", default=0.0))
    return tuple(_parse_hand(h, pointables, timestamp_us, frame_id, len(hands))
                 for h in hands)


def _parse_hand(h: Any, pointables: list[Any], timestamp_us: float, frame_id: int,
                n_hands: int) -> HandFrame:
    if not isinstance(h, dict):
        raise _Bad("bad_field", "a hand is not a JSON object")
    kind = h.get("type")
    if kind not in ("right", "left"):
        raise _Bad("bad_field", "hand.type is neither 'right' nor 'left'")
    palm = _vec3(h, "palmPosition", "hand") * MM_TO_M
    if float(np.max(np.abs(palm))) > MAX_RANGE_M:
        raise _Bad("out_of_range", f"palm reported {np.max(np.abs(palm)):.3g} m from the sensor")
    normal = _unit(_vec3(h, "palmNormal", "hand"), "hand.palmNormal")
    direction = _unit(_vec3(h, "direction", "hand"), "hand.direction")
    confidence = _number(h, "confidence", "hand", default=1.0)
    if not 0.0 <= confidence <= 1.0:
        raise _Bad("bad_field", "hand.confidence outside [0, 1]")
    hand_id = h.get("id")
    if hand_id is not None and (not isinstance(hand_id, int) or isinstance(hand_id, bool)):
        raise _Bad("bad_field", "hand.id is not an integer")
    fingers: list[Finger] = []
    for p in pointables:
        if not isinstance(p, dict) or p.get("tool"):
            continue
        owner = p.get("handId")
        # Fingers name their hand; a lone hand also takes fingers that do not.
        if owner is None and n_hands > 1:
            continue
        if owner is not None and hand_id is not None and owner != hand_id:
            continue
        fingers.append(_finger(p, direction))
    fingers.sort(key=lambda f: FINGER_NAMES.index(f.name))
    return HandFrame(
        timestamp_s=timestamp_us * 1e-6,
        palm_position_m=palm,
        palm_normal=normal,
        direction=direction,
        confidence=confidence,
        fingers=tuple(fingers),
        grab_strength=_number(h, "grabStrength", "hand", default=0.0),
        pinch_strength=_number(h, "pinchStrength", "hand", default=0.0),
        frame_id=frame_id,
        kind=kind,
        hand_id=hand_id,
    )
