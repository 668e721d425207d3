"""Camera mounts (fixed body -> camera transforms) and a minimal pinhole model.

Camera frame is OpenCV: x right, y down, z forward (optical axis). A mount is the lever arm of
the camera centre in the body frame and the rotation ``cam_to_body``. The paper's mount is the
lateral axis: the camera looks out of one wing, tilted down by a depression angle.

The pinhole here is only for geometric in-image checks inside :mod:`vehicles` (the full camera
model with distortion lives in :mod:`sensors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vehicles.errors import VehicleValueError
from vehicles.state import VehicleState
from vehicles.state import readonly_copy as _ro


@dataclass(frozen=True)
class CameraMount:
    """A fixed camera pose on a vehicle body.

    Parameters
    ----------
    lever_arm_body : (3,) float
        Camera centre in the body frame (m), relative to the body origin (CG).
    cam_to_body : (3, 3) float
        Rotation with ``v_body = R @ v_cam``.
    side : str
        ``"right"``, ``"left"`` or ``"other"``: which way a lateral mount looks.
    depression : float
        Depression of the optical axis below the body y axis (rad), lateral mounts only.
    """

    lever_arm_body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cam_to_body: np.ndarray = field(default_factory=lambda: np.eye(3))
    side: str = "other"
    depression: float = 0.0

    def __post_init__(self) -> None:
        arm = _ro(self.lever_arm_body)
        rot = _ro(self.cam_to_body)
        if arm.shape != (3,) or not np.all(np.isfinite(arm)):
            raise VehicleValueError(f"lever_arm_body must be a finite (3,) vector, got {arm!r}")
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
            raise VehicleValueError(f"cam_to_body must be a (3, 3) rotation matrix, got {rot!r}")
        if np.linalg.det(rot) < 0:
            raise VehicleValueError("cam_to_body must be a proper rotation (det +1), got det -1")
        object.__setattr__(self, "lever_arm_body", arm)
        object.__setattr__(self, "cam_to_body", rot)

    @classmethod
    def lateral(
        cls,
        side: str = "right",
        depression: float = math.radians(30.0),
        lever_arm_body=(0.0, 0.0, 0.0),
    ) -> CameraMount:
        """Camera looking out of the ``side`` wing, optical axis ``depression`` rad below it.

        Image x points aft for a right-looking camera and forward for a left-looking one, so
        the image is upright (y down) in level flight.
        """
        if side not in ("right", "left"):
            raise VehicleValueError(f"side must be 'right' or 'left', got {side!r}")
        if not (-math.pi / 2 < depression < math.pi / 2):
            raise VehicleValueError(f"depression must be in (-pi/2, pi/2) rad, got {depression!r}")
        c, s = math.cos(depression), math.sin(depression)
        if side == "right":
            z = np.array([0.0, c, s])
            x = np.array([-1.0, 0.0, 0.0])
        else:
            z = np.array([0.0, -c, s])
            x = np.array([1.0, 0.0, 0.0])
        y = np.cross(z, x)
        return cls(np.asarray(lever_arm_body, float), np.column_stack([x, y, z]), side, depression)

    @property
    def orbit_direction(self) -> str:
        """Orbit sense that keeps a centre point in view: ``"cw"`` (right) or ``"ccw"`` (left)."""
        if self.side == "right":
            return "cw"
        if self.side == "left":
            return "ccw"
        raise VehicleValueError(f"mount side {self.side!r} has no orbit direction")

    def cam_to_enu(self, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose in ENU.

        Returns
        -------
        r_cam_to_enu : (3, 3) float
        p_cam_enu : (3,) float
            Camera centre in ENU (m).
        """
        return self.pose_enu(state.body_to_enu, state.p_enu)

    def pose_enu(self, body_to_enu: np.ndarray, p_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose in ENU of a body at ``p_enu`` (3,) with attitude ``body_to_enu`` (3, 3).

        Returns
        -------
        r_cam_to_enu : (3, 3) float
        p_cam_enu : (3,) float
        """
        return body_to_enu @ self.cam_to_body, p_enu + body_to_enu @ self.lever_arm_body


@dataclass(frozen=True)
class Pinhole:
    """Ideal pinhole camera (no distortion), default 1024 x 768 like the Sony XCD-X710CR.

    Parameters
    ----------
    fx, fy, cx, cy : float
        Intrinsics (pixels).
    width, height : int
        Image size (pixels).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 1024
    height: int = 768

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise VehicleValueError(f"Pinhole.{name} must be > 0, got {v!r}")
        if self.width <= 0 or self.height <= 0:
            raise VehicleValueError(
                f"Pinhole size must be positive, got {self.width} x {self.height}"
            )

    @classmethod
    def from_fov(cls, hfov: float, width: int = 1024, height: int = 768) -> Pinhole:
        """Square pixels, horizontal field of view ``hfov`` (rad), principal point at the image
        centre in the OpenCV convention (pixel centres at integers): ``((w - 1) / 2, (h - 1) / 2)``,
        as ``sensors.camera.CameraModel`` has it; the simulation passes the camera model's own
        principal point (``sim.mission.pinhole_of``)."""
        if not (0.0 < hfov < math.pi):
            raise VehicleValueError(f"hfov must be in (0, pi) rad, got {hfov!r}")
        f = 0.5 * width / math.tan(0.5 * hfov)
        return cls(f, f, 0.5 * (width - 1), 0.5 * (height - 1), width, height)

    @property
    def hfov(self) -> float:
        """Horizontal field of view (rad)."""
        return 2.0 * math.atan(0.5 * self.width / self.fx)

    @property
    def vfov(self) -> float:
        """Vertical field of view (rad)."""
        return 2.0 * math.atan(0.5 * self.height / self.fy)

    def project(self, p_cam) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points.

        Parameters
        ----------
        p_cam : (n, 3) float

        Returns
        -------
        uv : (n, 2) float
            Pixel coordinates (NaN behind the camera).
        visible : (n,) bool
            In front of the camera and inside the image.
        """
        p = np.atleast_2d(np.asarray(p_cam, dtype=float))
        z = p[:, 2]
        front = z > 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(front, self.fx * p[:, 0] / z + self.cx, np.nan)
            v = np.where(front, self.fy * p[:, 1] / z + self.cy, np.nan)
        inside = front & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return np.column_stack([u, v]), inside

    def project_enu(self, points_enu, state: VehicleState, mount: CameraMount):
        """Project ENU points (n, 3) seen from ``state`` through ``mount``; see :meth:`project`."""
        r, c = mount.cam_to_enu(state)
        p = np.atleast_2d(np.asarray(points_enu, dtype=float)) - c
        return self.project(p @ r)
