"""The field: object shapes, their placement, the assets they are made of.

Modules
-------
geometry
    Viewing directions (object frame; azimuth / elevation) and projected areas of meshes.
assets
    The repository's ``assets/``: textures and OBJ meshes (read with trimesh).
shapes
    :class:`ObjectShape` and the kinds (white square, patterned cylinder, utility vehicle,
    clutter, ground): meshes, materials, ground-truth projected area.
field
    :class:`PlacedObject` (a shape at an ENU pose) and :class:`Field` (the objects and ground).
placement
    :func:`build_field`: a scenario's declared objects and clutter, with :class:`IdMap`.
"""

from sim.errors import WorldError
from sim.world.assets import ASSETS_DIR, load_obj_groups, read_texture
from sim.world.field import Field, PlacedObject
from sim.world.geometry import (
    angles_from_direction,
    convex_mesh_projected_area,
    direction_from_angles,
    mesh_projected_area,
)
from sim.world.placement import IdMap, build_field
from sim.world.shapes import (
    Dam,
    FenceLine,
    Ground,
    ObjectShape,
    PatternedCylinder,
    Road,
    Shed,
    Tree,
    UtilityVehicle,
    WaterTank,
    WhiteSquare,
)

__all__ = [
    "ASSETS_DIR",
    "Dam",
    "FenceLine",
    "Field",
    "Ground",
    "IdMap",
    "ObjectShape",
    "PatternedCylinder",
    "PlacedObject",
    "Road",
    "Shed",
    "Tree",
    "UtilityVehicle",
    "WaterTank",
    "WhiteSquare",
    "WorldError",
    "angles_from_direction",
    "build_field",
    "convex_mesh_projected_area",
    "direction_from_angles",
    "load_obj_groups",
    "mesh_projected_area",
    "read_texture",
]
