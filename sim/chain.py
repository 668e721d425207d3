"""One vehicle's camera chain: trigger -> render -> ISP -> segmentation -> observations.

The chain is pure sensing: it takes a camera pose and a trigger event and returns the frame's
images and observations. It neither steps vehicles nor fuses nor records (the runner and its
observers do).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sensors.camera import CameraModel, CameraSettings
from sensors.isp import demosaic, expose
from sensors.observe import FrameObservations, KnownObject, associate
from sensors.render import Scene
from sensors.segment import Segmenter
from sensors.trigger import HardwareTrigger, TriggerEvent

STAGES = ("render", "remap", "isp", "demosaic", "segment", "observe")


def fusable_batches(
    frame_obs: FrameObservations, object_ids
) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The fusable observations of ``object_ids`` in a frame, grouped per object.

    Returns
    -------
    dict of object id -> (directions (m, 3), area_m2 (m,), variance_m4 (m,)), ids in order.
    """
    out = {}
    good = [o for o in frame_obs.observations if o.fusable and o.object_id in object_ids]
    for oid in sorted({o.object_id for o in good}):
        mine = [o for o in good if o.object_id == oid]
        out[oid] = (np.array([o.direction for o in mine]), np.array([o.area_m2 for o in mine]),
                    np.array([o.variance_m4 for o in mine]))
    return out


@dataclass(frozen=True)
class CameraFrame:
    """One delivered frame.

    Attributes
    ----------
    vehicle : str
    event : TriggerEvent
    cam_to_enu : (4, 4) float
        Camera pose at mid-exposure.
    observations : FrameObservations
    raw : (h, w) uint8 or None
        Bayer frame (kept only when frames are saved).
    rgb : (h, w, 3) uint8 or None
        Demosaiced frame (kept only when frames are saved).
    """

    vehicle: str
    event: TriggerEvent
    cam_to_enu: np.ndarray
    observations: FrameObservations
    raw: np.ndarray | None = None
    rgb: np.ndarray | None = None


class CameraChain:
    """The camera of one vehicle.

    Parameters
    ----------
    vehicle : str
        Owner's id.
    camera : CameraModel
    settings : CameraSettings
    trigger : HardwareTrigger
    scene : Scene
        Shared renderer scene of the field.
    known : list of KnownObject
        The surveyed objects to associate blobs with.
    rng : numpy.random.Generator
        Image noise source (one per camera).
    """

    def __init__(
        self,
        vehicle: str,
        camera: CameraModel,
        settings: CameraSettings,
        trigger: HardwareTrigger,
        scene: Scene,
        known: list[KnownObject],
        rng: np.random.Generator,
    ) -> None:
        self.vehicle = vehicle
        self.camera = camera
        self.settings = settings
        self.trigger = trigger
        self.scene = scene
        self.known = list(known)
        self.rng = rng
        self.segmenter = Segmenter(camera)
        self.stage_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.frames = 0

    def render(self, cam_to_enu: np.ndarray) -> np.ndarray:
        """Render the scene radiance (h, w, 3) uint8 seen from ``cam_to_enu`` (GL thread)."""
        timings: dict[str, float] = {}
        out = self.scene.render(cam_to_enu, self.camera, timings=timings)
        self.stage_s["render"] += timings.get("render", 0.0)
        self.stage_s["remap"] += timings.get("remap", 0.0)
        return out.rgb

    def develop(self, event: TriggerEvent, cam_to_enu: np.ndarray, radiance: np.ndarray,
                keep_images: bool) -> CameraFrame:
        """Expose, demosaic, segment and observe a rendered frame.

        May run on a worker thread (it touches only this chain's generator and segmenter);
        frames of one chain must be developed in trigger order.
        """
        t0 = time.perf_counter()
        raw = expose(radiance, self.settings, self.rng, exposure_s=event.exposure_s)
        t1 = time.perf_counter()
        rgb = demosaic(raw)
        t2 = time.perf_counter()
        blobs = self.segmenter.segment(rgb)
        t3 = time.perf_counter()
        rules = self.segmenter.rules
        obs = associate(blobs, self.known, cam_to_enu, self.camera, t_trigger=event.t_stamp,
                        frame_seq=event.seq,
                        min_solidity={r.kind: r.min_solidity for r in rules},
                        observable_kinds=tuple(r.kind for r in rules))
        t4 = time.perf_counter()
        for k, dt in zip(STAGES[2:], (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            self.stage_s[k] += dt
        self.frames += 1
        return CameraFrame(self.vehicle, event, cam_to_enu, obs,
                     raw if keep_images else None, rgb if keep_images else None)

    def process(self, event: TriggerEvent, cam_to_enu: np.ndarray,
                keep_images: bool) -> CameraFrame:
        """Render and develop one frame."""
        return self.develop(event, cam_to_enu, self.render(cam_to_enu), keep_images)
