"""The MAVLink dialect and ids the project uses (pymavlink's generated ``ardupilotmega``).

``ardupilotmega`` (MAVLink 2) holds the common set plus CAMERA_FEEDBACK and WIND. Its parser
also reads MAVLink 1 frames.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: Component id of a vehicle's autopilot.
COMP_AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1
#: Component id of a vehicle's camera.
COMP_CAMERA = mavlink.MAV_COMP_ID_CAMERA
#: HEARTBEAT types that are vehicles (replayed by default); everything else (ground stations,
#: cameras, gimbals, ...) is not.
VEHICLE_TYPES = {
    **{getattr(mavlink, f"MAV_TYPE_{n}"): "uav" for n in (
        "FIXED_WING", "QUADROTOR", "COAXIAL", "HELICOPTER", "AIRSHIP", "HEXAROTOR", "OCTOROTOR",
        "TRICOPTER", "FLAPPING_WING", "VTOL_DUOROTOR", "VTOL_QUADROTOR", "VTOL_TILTROTOR",
        "DODECAROTOR", "DECAROTOR", "GENERIC_MULTIROTOR", "VTOL_GYRODYNE")},
    **{getattr(mavlink, f"MAV_TYPE_{n}"): "ugv" for n in (
        "GROUND_ROVER", "SURFACE_BOAT", "GROUND_QUADRUPED")},
}
#: ArduPilot's AUTO custom mode (ArduPlane and Rover both number it 10).
MODE_AUTO = 10
#: ArduPlane's LOITER custom mode.
MODE_LOITER = 12


def new_link(system: int, component: int) -> mavlink.MAVLink:
    """A pymavlink encoder / decoder for one (system, component), MAVLink 2, no file."""
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.robust_parsing = True
    return mav
