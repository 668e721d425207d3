"""One vehicle's camera chain: trigger -> render -> ISP -> segmentation -> observations.

The chain is pure sensing: it takes a camera pose and a trigger event and returns the frame's
images and observations. It neither steps vehicles nor fuses nor records (the runner and its
observers do).

Sensing modes (:data:`SENSING_MODES`)
-------------------------------------
``"windows"`` (default)
    Only windows of the frame around the known objects are rendered, exposed, demosaiced and
    segmented (:func:`sensors.windows.object_windows`: the association gate, the object's extent
    and a margin for the segmentation's neighbourhood). Each window's rendered pixels and raw
    values equal those of the whole frame (same MSAA samples, same remap, the same per-pixel
    counter-based noise of :mod:`sensors.isp`), so the known objects' observations are those
    of ``"full_frame"`` (``tests/sim/test_chain_windows.py``). Full frames are still rendered
    for the frames whose images are kept (saved every ``frames_every`` frames, and one every
    ``image_every_s`` for the thumbnails), and are then segmented in the same windows, so
    keeping images does not change the observations.
``"analytic"``
    No pixels (:class:`AnalyticChain`, :mod:`sensors.analytic`): the same trigger, mounts and
    frames, each observation drawn from the observation model around the object's true
    projected area, visibility by the frustum, the association gate and ray-tested occlusion.
    For large sweeps; it models no segmentation bias nor any unexpected blob.
``"full_frame"``
    The whole frame goes through the chain. Use it to see what a camera would see: a blob
    outside every window (an unexpected object, a false detection, clutter that looks like a
    target) is only found in this mode, and ``frames.csv``'s ``n_unassociated`` counts the
    blobs of the whole frame here but only those inside the windows in ``"windows"`` mode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from sensors.camera import CameraModel, CameraSettings
from sensors.isp import demosaic, expose, expose_windows
from sensors.observe import FrameObservations, KnownObject, associate
from sensors.obsmodel import AreaModel, relative_exposure
from sensors.render import Lighting, Scene
from sensors.segment import Segmenter, rules_for_exposure
from sensors.trigger import HardwareTrigger, TriggerEvent
from sensors.windows import object_windows
from sim.calibrate import area_model_for
from sim.errors import SimError

STAGES = ("render", "remap", "isp", "demosaic", "segment", "observe")
#: What :class:`CameraChain` processes of each frame (module notes).
SENSING_MODES = ("windows", "full_frame")
#: Every mode of :func:`make_chain`: the pixel modes and ``"analytic"`` (:class:`AnalyticChain`).
ALL_SENSING_MODES = (*SENSING_MODES, "analytic")
#: Association gate of the chain (``sensors.observe.associate``), also sizing the windows.
GATE_MIN_PX = 6.0
GATE_SCALE = 1.0
#: In ``"windows"`` mode with images kept, a full frame at least this often (s) for thumbnails
#: (the run directory keeps one thumbnail and one close-up per object at most this often).
IMAGE_EVERY_S = 2.0


def init_develop_worker() -> None:
    """Thread initializer of the develop worker: one numba thread for the ISP kernel there.

    On a few cores the worker's numba threads would compete with the renderer's llvmpipe
    threads; the setting is local to the calling thread.
    """
    import numba

    numba.set_num_threads(1)


def fusable_batches(
    frame_obs: FrameObservations, object_ids
) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The fusable observations of ``object_ids`` in a frame, grouped per object.

    Returns
    -------
    dict of object id -> (directions (m, 3), area_m2 (m,), variance_m4 (m,), pixel_area (m,)),
    ids in order.
    """
    out = {}
    good = [o for o in frame_obs.observations if o.fusable and o.object_id in object_ids]
    for oid in sorted({o.object_id for o in good}):
        mine = [o for o in good if o.object_id == oid]
        out[oid] = (np.array([o.direction for o in mine]), np.array([o.area_m2 for o in mine]),
                    np.array([o.variance_m4 for o in mine]),
                    np.array([o.pixel_area for o in mine]))
    return out


@dataclass(frozen=True)
class Radiance:
    """What the render thread hands to :meth:`CameraChain.develop`.

    Attributes
    ----------
    windows : tuple of (x0, y0, x1, y1) int or None
        The frame's windows (None: the whole frame is developed and segmented).
    rgb : (h, w, 3) uint8 or None
        The whole rendered frame (None when only the windows were rendered).
    patches : tuple of (y1 - y0, x1 - x0, 3) uint8
        The windows' radiance when only they were rendered.
    """

    windows: tuple[tuple[int, int, int, int], ...] | None
    rgb: np.ndarray | None = None
    patches: tuple[np.ndarray, ...] = ()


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
    sensing : {"windows", "full_frame"}
        What of each frame is processed (module notes).
    keep_images : bool
        Images of some frames are kept for the observers (then full frames are rendered for
        them in ``"windows"`` mode).
    frames_every : int
        With ``keep_images``: every ``frames_every``-th frame (counting from 0) is a full frame
        (the frames saved); 0: none for that reason.
    image_every_s : float
        With ``keep_images``: a full frame at least every this many seconds (thumbnails).
    pose_uncertainty_rad : float
        Widening of the windows for the uncertainty of the pose placing them (see
        :func:`sensors.windows.object_windows`; 0 in the simulation, where it is exact).
    area_model : AreaModel, optional
        The camera's calibrated area model; default: its file in ``assets/calibration/``.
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
        sensing: str = "windows",
        keep_images: bool = False,
        frames_every: int = 0,
        image_every_s: float = IMAGE_EVERY_S,
        pose_uncertainty_rad: float = 0.0,
        area_model: AreaModel | None = None,
    ) -> None:
        if sensing not in SENSING_MODES:
            raise SimError(f"camera chain of {vehicle!r}: sensing={sensing!r}, expected one of "
                           f"{list(SENSING_MODES)}")
        if not (isinstance(frames_every, int) and frames_every >= 0):
            raise SimError(f"camera chain of {vehicle!r}: frames_every={frames_every!r}, "
                           "expected an integer >= 0")
        if not (math.isfinite(image_every_s) and image_every_s > 0):
            raise SimError(f"camera chain of {vehicle!r}: image_every_s={image_every_s!r}, "
                           "expected a finite number of seconds > 0")
        self.sensing = sensing
        self.keep_images = bool(keep_images)
        self.frames_every = frames_every
        self.image_every_s = float(image_every_s)
        self.pose_uncertainty_rad = float(pose_uncertainty_rad)
        self._rendered = 0
        self._last_image_t = -math.inf
        self.vehicle = vehicle
        self.camera = camera
        self.settings = settings
        self.trigger = trigger
        self.scene = scene
        self.known = list(known)
        self.rng = rng
        # value thresholds follow the frames' exposure (shutter or pulse width, and gain)
        self.segmenter = Segmenter(
            camera, rules_for_exposure(relative_exposure(settings, trigger.exposure_s)))
        self.area_model = area_model if area_model is not None else area_model_for(camera)
        self.stage_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.frames = 0

    def windows(self, cam_to_enu: np.ndarray) -> tuple[tuple[int, int, int, int], ...]:
        """The frame's windows around the known objects at pose ``cam_to_enu``."""
        return tuple(object_windows(self.known, cam_to_enu, self.camera, GATE_MIN_PX, GATE_SCALE,
                                    self.pose_uncertainty_rad))

    def _wants_image(self, event: TriggerEvent | None) -> bool:
        k = self._rendered
        if not self.keep_images:
            return False
        if self.frames_every and k % self.frames_every == 0:
            return True
        t = event.t_stamp if event is not None else 0.0
        return t - self._last_image_t >= self.image_every_s

    def render(self, cam_to_enu: np.ndarray, event: TriggerEvent | None = None) -> Radiance:
        """Render the scene radiance seen from ``cam_to_enu`` (GL thread).

        The whole frame in ``"full_frame"`` mode and for the frames whose images are kept, the
        windows only otherwise; frames must be rendered in trigger order (``event`` gives the
        time of the thumbnails' full frames).
        """
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        wins = None if self.sensing == "full_frame" else self.windows(cam_to_enu)
        t_win = time.perf_counter() - t0  # placing the windows counts as rendering
        if wins is None or self._wants_image(event):
            rgb = self.scene.render(cam_to_enu, self.camera, timings=timings, ids=False).rgb
            if self.keep_images:
                self._last_image_t = event.t_stamp if event is not None else 0.0
            out = Radiance(wins, rgb=rgb)
        else:
            out = Radiance(wins, patches=tuple(
                self.scene.render_windows(cam_to_enu, self.camera, wins, timings=timings)))
        self._rendered += 1
        self.stage_s["render"] += timings.get("render", 0.0) + t_win
        self.stage_s["remap"] += timings.get("remap", 0.0)
        return out

    def develop(self, event: TriggerEvent, cam_to_enu: np.ndarray, radiance: Radiance,
                keep_images: bool) -> CameraFrame:
        """Expose, demosaic, segment and observe a rendered frame.

        May run on a worker thread (it touches only this chain's generator and segmenter);
        frames of one chain must be developed in trigger order. Each frame draws its noise key
        from the generator in every mode, so it advances the same way whatever is rendered.
        """
        t0 = time.perf_counter()
        shape = (self.camera.height, self.camera.width)
        raw = rgb = None
        wins = radiance.windows
        if radiance.rgb is not None:
            raw = expose(radiance.rgb, self.settings, self.rng, exposure_s=event.exposure_s)
            raws = None if wins is None else [raw[y0:y1, x0:x1] for x0, y0, x1, y1 in wins]
        else:
            raws = expose_windows(radiance.patches, wins, shape, self.settings, self.rng,
                                  exposure_s=event.exposure_s)
        t1 = time.perf_counter()
        if raw is not None and (keep_images or raws is None):
            rgb = demosaic(raw)
        patches = None if raws is None else [demosaic(r) for r in raws]
        t2 = time.perf_counter()
        if patches is None:
            blobs = self.segmenter.segment(rgb)
        else:
            blobs = self.segmenter.segment_windows(patches, wins)
        t3 = time.perf_counter()
        rules = self.segmenter.rules
        obs = associate(blobs, self.known, cam_to_enu, self.camera, t_trigger=event.t_stamp,
                        frame_seq=event.seq, gate_min_px=GATE_MIN_PX, gate_scale=GATE_SCALE,
                        area_model=self.area_model,
                        exposure=relative_exposure(self.settings, event.exposure_s),
                        light=self.scene.lighting.level_light,
                        sun_enu=self.scene.lighting.sun_direction_enu,
                        min_solidity={r.kind: r.min_solidity for r in rules},
                        observable_kinds=tuple(r.kind for r in rules))
        t4 = time.perf_counter()
        for k, dt in zip(STAGES[2:], (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            self.stage_s[k] += dt
        self.frames += 1
        keep = keep_images and rgb is not None
        return CameraFrame(self.vehicle, event, cam_to_enu, obs, raw if keep else None,
                     rgb if keep else None)

    def process(self, event: TriggerEvent, cam_to_enu: np.ndarray,
                keep_images: bool) -> CameraFrame:
        """Render and develop one frame."""
        return self.develop(event, cam_to_enu, self.render(cam_to_enu, event), keep_images)


class AnalyticChain:
    """The camera of one vehicle in ``"analytic"`` sensing mode: no pixels.

    Same trigger, mount and frames as :class:`CameraChain` and the same interface
    (:meth:`render` then :meth:`develop`), but each frame's observations come from
    :class:`sensors.analytic.AnalyticSensor` (geometry, ray-tested occlusion and the observation
    model around the true projected area). Frames carry no images.

    Parameters
    ----------
    vehicle : str
    camera : CameraModel
    settings : CameraSettings
    trigger : HardwareTrigger
    sensor : AnalyticSensor
    """

    sensing = "analytic"

    def __init__(self, vehicle: str, camera: CameraModel, settings: CameraSettings,
                 trigger: HardwareTrigger, sensor) -> None:
        self.vehicle = vehicle
        self.camera = camera
        self.settings = settings
        self.trigger = trigger
        self.sensor = sensor
        self.stage_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.frames = 0

    def render(self, cam_to_enu: np.ndarray, event: TriggerEvent | None = None) -> None:
        """Nothing to render."""
        return None

    def develop(self, event: TriggerEvent, cam_to_enu: np.ndarray, radiance: None,
                keep_images: bool) -> CameraFrame:
        """The frame's observations (timed as the ``observe`` stage)."""
        t0 = time.perf_counter()
        obs = self.sensor.observe(cam_to_enu, event.t_stamp, frame_seq=event.seq)
        self.stage_s["observe"] += time.perf_counter() - t0
        self.frames += 1
        return CameraFrame(self.vehicle, event, cam_to_enu, obs)

    def process(self, event: TriggerEvent, cam_to_enu: np.ndarray,
                keep_images: bool) -> CameraFrame:
        """Develop one frame."""
        return self.develop(event, cam_to_enu, None, keep_images)


def make_chain(vehicle: str, camera: CameraModel, settings: CameraSettings,
               trigger: HardwareTrigger, scene: Scene | None, known: list[KnownObject],
               rng: np.random.Generator, sensing: str = "windows", field=None,
               keep_images: bool = False, frames_every: int = 0, pass_bias: bool = False,
               direction_mesh=None, lighting: Lighting | None = None):
    """The camera chain of one vehicle for a sensing mode (:data:`ALL_SENSING_MODES`).

    ``"analytic"`` needs the ``field`` (:class:`sim.world.Field`) and no ``scene``; the pixel
    modes need the ``scene``. ``pass_bias``: the analytic sensor draws each object's calibrated
    pass bias (:class:`sensors.analytic.AnalyticSensor`), ``direction_mesh`` (a
    :class:`fusion.Mesh`) its direction biases on that mesh's nodes; the pixel modes have their
    own. ``lighting``: the scene's light, which sets the analytic sensor's variances (the area
    model's ``light`` and sun inputs; default :class:`sensors.render.Lighting`); the pixel
    modes take it from the ``scene``.
    """
    if sensing == "analytic":
        from sim.analytic import analytic_sensor

        light = lighting or Lighting()
        if field is None:
            raise SimError(f"camera chain of {vehicle!r}: analytic sensing needs the field")
        sensor = analytic_sensor(field, known, camera, rng, GATE_MIN_PX, GATE_SCALE,
                                 exposure=relative_exposure(settings), pass_bias=pass_bias,
                                 direction_mesh=direction_mesh,
                                 light=light.level_light, sun_enu=light.sun_direction_enu)
        return AnalyticChain(vehicle, camera, settings, trigger, sensor)
    if sensing not in SENSING_MODES:
        raise SimError(f"camera chain of {vehicle!r}: sensing={sensing!r}, expected one of "
                       f"{list(ALL_SENSING_MODES)}")
    return CameraChain(vehicle, camera, settings, trigger, scene, known, rng, sensing=sensing,
                       keep_images=keep_images, frames_every=frames_every)
