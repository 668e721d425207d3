"""Camera emulation: camera model, trigger, off-screen renderer, ISP, segmentation."""

from sensors.camera import CameraModel, CameraSettings, load_calibration, look_at, save_calibration
from sensors.errors import DependencyNotInstalled, SensorError, SensorValueError
from sensors.observe import AreaObservation, FrameObservations, KnownObject, associate
from sensors.render import Lighting, Material, MeshPart, RenderItem, RenderOutput, Scene
from sensors.segment import Blob, KindRule, Segmenter, default_rules
from sensors.trigger import HardwareTrigger, TriggerConfig, TriggerEvent

__all__ = [
    "AreaObservation",
    "Blob",
    "CameraModel",
    "CameraSettings",
    "DependencyNotInstalled",
    "FrameObservations",
    "HardwareTrigger",
    "KindRule",
    "KnownObject",
    "Lighting",
    "Material",
    "MeshPart",
    "RenderItem",
    "RenderOutput",
    "Scene",
    "Segmenter",
    "SensorError",
    "SensorValueError",
    "TriggerConfig",
    "TriggerEvent",
    "associate",
    "default_rules",
    "load_calibration",
    "look_at",
    "save_calibration",
]
