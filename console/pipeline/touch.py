"""Which buoys the hand touches: the hand's collision shapes against each buoy's sphere.

A buoy of radius r centred at c is touched when some shape of the hand (the last arm
link, which carries the palm, and every link beyond it) comes within r of c, that is when
the shape and the sphere overlap (signed distance <= 0), or when the tool point itself is
within r (for arms whose URDF has no collision geometry).
"""

from __future__ import annotations

from collections.abc import Sequence

import coal
import numpy as np
import pinocchio as pin

from console.pipeline.collision import CollisionChecker
from console.pipeline.trial import Buoy


class TouchSensor:
    def __init__(self, checker: CollisionChecker, buoys: Sequence[Buoy]) -> None:
        self._checker = checker
        self.buoys = tuple(buoys)
        model = pin.GeometryModel()
        hand = [obj for obj in checker.robot_geometry.geometryObjects
                if obj.parentJoint in checker.hand_joint_ids]
        for obj in hand:
            model.addGeometryObject(pin.GeometryObject(obj))
        for buoy in self.buoys:
            placement = checker.base_placement * pin.SE3(np.eye(3), np.array(buoy.centre_m))
            model.addGeometryObject(pin.GeometryObject(
                f"buoy:{buoy.name}", 0, placement, coal.Sphere(buoy.radius_m)))
        self._pair_buoy: list[str] = []
        for k, buoy in enumerate(self.buoys):
            for a in range(len(hand)):
                model.addCollisionPair(pin.CollisionPair(a, len(hand) + k))
                self._pair_buoy.append(buoy.name)
        self._model = model
        self._data = pin.GeometryData(model)
        self._pdata = checker.model.createData()

    def touched(self, q: np.ndarray, tip_m: np.ndarray) -> frozenset[str]:
        """The buoys touched at command q (``Robot.joint_names`` order), tool at tip_m."""
        out = {b.name for b in self.buoys
               if float(np.linalg.norm(tip_m - np.array(b.centre_m))) <= b.radius_m}
        if self._pair_buoy:
            pin.computeDistances(self._checker.model, self._pdata, self._model, self._data,
                                 self._checker.full_config(q))
            out.update(name for name, r in zip(self._pair_buoy, self._data.distanceResults,
                                               strict=True) if r.min_distance <= 0.0)
        return frozenset(out)
