"""Camera emulation: camera model, trigger, off-screen renderer, ISP, segmentation."""

from sensors.errors import DependencyNotInstalled, SensorError, SensorValueError

__all__ = ["DependencyNotInstalled", "SensorError", "SensorValueError"]
