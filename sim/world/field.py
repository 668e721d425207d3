"""The placed field: object shapes at ENU poses, plus the ground.

A :class:`PlacedObject` places a shape in the ENU field with a position and a yaw
(counter-clockwise about z from east). The renderer receives plain data:
:meth:`Field.render_items` gives ``sensors.render.RenderItem``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sensors.observe import KnownObject
from sensors.render import RenderItem
from sim.errors import WorldError
from sim.world.shapes import Ground, ObjectShape


@dataclass(frozen=True)
class PlacedObject:
    """An object kind placed in the field.

    Parameters
    ----------
    object_id : int
        Unique id (>= 1), also the renderer's instance id.
    shape : ObjectShape
        What it is (``shape.kind`` names its kind).
    position_enu : (3,) float
        Position of the object frame's origin (footprint centre on the ground), ENU metres.
    yaw : float
        Rotation about up, radians, counter-clockwise from east.
    name : str
        Label.
    """

    object_id: int
    shape: ObjectShape
    position_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.object_id, int | np.integer) or self.object_id < 1:
            raise WorldError(f"PlacedObject.object_id={self.object_id!r}, expected an int >= 1")
        p = np.asarray(self.position_enu, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise WorldError(
                f"PlacedObject {self.object_id}: position_enu={self.position_enu!r}, expected "
                "3 finite numbers"
            )
        if not math.isfinite(self.yaw):
            raise WorldError(f"PlacedObject {self.object_id}: yaw={self.yaw!r}, expected finite")

    @property
    def object_to_enu(self) -> np.ndarray:
        """(4, 4) rigid transform of the object frame into ENU."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = self.position_enu
        return T

    @property
    def centre_enu(self) -> np.ndarray:
        """(3,) the object's centre in ENU."""
        T = self.object_to_enu
        return T[:3, :3] @ self.shape.centre + T[:3, 3]

    def view_direction(self, camera_enu: np.ndarray) -> np.ndarray:
        """Unit vector(s) (m, 3) from the object's centre to camera position(s), object frame."""
        cam = np.atleast_2d(np.asarray(camera_enu, dtype=np.float64))
        d = cam - self.centre_enu
        d_obj = d @ self.object_to_enu[:3, :3]
        return d_obj / np.linalg.norm(d_obj, axis=1, keepdims=True)

    def known_object(self) -> KnownObject:
        """The observer's knowledge of this object (pose, centre, size) for association."""
        return KnownObject(int(self.object_id), self.shape.kind, self.object_to_enu,
                           self.centre_enu, self.shape.radius_m,
                           min(self.shape.near_side_m, self.shape.radius_m))

    def render_item(self) -> RenderItem:
        """Plain renderer input."""
        return RenderItem(int(self.object_id), self.shape.parts(), self.object_to_enu,
                          layer=self.shape.layer, name=self.name or self.shape.kind)


@dataclass(frozen=True)
class Field:
    """The whole field: ground plus objects.

    Parameters
    ----------
    objects : tuple of PlacedObject
        Objects with unique ids.
    ground : Ground
        The ground plane (id :attr:`ground_id`).
    ground_id : int
        Renderer id of the ground.
    """

    objects: tuple[PlacedObject, ...]
    ground: Ground = field(default_factory=Ground)
    ground_id: int = 1

    def __post_init__(self) -> None:
        ids = [o.object_id for o in self.objects] + [self.ground_id]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise WorldError(f"Field: duplicate object ids {dup} (ground_id={self.ground_id})")

    def by_id(self, object_id: int) -> PlacedObject:
        """The object with this id."""
        for o in self.objects:
            if o.object_id == object_id:
                return o
        raise WorldError(f"Field: no object with id {object_id!r}; "
                         f"ids are {[o.object_id for o in self.objects]}")

    def of_kind(self, kind: str) -> tuple[PlacedObject, ...]:
        """Objects whose ``shape.kind`` is ``kind``."""
        return tuple(o for o in self.objects if o.shape.kind == kind)

    def known_objects(self) -> list[KnownObject]:
        """Every object as a ``sensors.observe.KnownObject`` (clutter included; association
        ignores kinds the segmentation does not detect)."""
        return [o.known_object() for o in self.objects]

    def render_items(self) -> list[RenderItem]:
        """Ground, then ground-layer objects, then solids, as ``sensors.render.RenderItem``."""
        ground = RenderItem(self.ground_id, self.ground.parts(), np.eye(4), layer="ground",
                            name="ground")
        return [ground] + [o.render_item() for o in self.objects]
