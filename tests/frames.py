"""Build Leap v6 frames for tests (the same JSON shape the recordings hold)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from console.inputs.leap_json import finger_json


def hand_json(palm_mm=(0.0, 200.0, 0.0), direction=(0.0, 0.0, -1.0), normal=(0.0, -1.0, 0.0),
              kind: str = "right", confidence: float = 1.0, hand_id: int = 1,
              grab: float = 0.0) -> dict[str, Any]:
    return {
        "id": hand_id, "type": kind, "confidence": confidence,
        "palmPosition": list(map(float, palm_mm)), "palmNormal": list(map(float, normal)),
        "direction": list(map(float, direction)), "grabStrength": grab, "pinchStrength": 0.0,
    }


def frame_dict(t_s: float, hands: list[dict[str, Any]] | None = None, fingers: bool = True,
               frame_id: int = 1) -> dict[str, Any]:
    hands = [hand_json()] if hands is None else hands
    pointables = []
    if fingers:
        for h in hands:
            palm = np.array(h["palmPosition"])
            pointables += [finger_json(i, palm, h.get("grabStrength", 0.0), h["id"])
                           for i in range(5)]
    return {"id": frame_id, "timestamp": round(t_s * 1e6), "hands": hands,
            "pointables": pointables}


def frame(t_s: float, palm_mm=(0.0, 200.0, 0.0), **kw: Any) -> str:
    hand_kw = {k: kw.pop(k) for k in ("direction", "normal", "kind", "confidence", "grab",
                                       "hand_id") if k in kw}
    return json.dumps(frame_dict(t_s, [hand_json(palm_mm, **hand_kw)], **kw))
