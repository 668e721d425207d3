"""MAVLink telemetry: recording, live streaming and reading ground-station logs.

Every MAVLink frame is encoded and decoded by pymavlink (the ``ardupilotmega`` dialect,
MAVLink 2; MAVLink 1 frames are read too).

Modules
-------
dialect     the pymavlink dialect and the system / component ids used
encode      one vehicle's messages from its states and frames, at configured rates
tlog        the ``.tlog`` writer and the robust reader
live        sending the same messages live over a pymavlink connection string
recorder    the run observer writing ``telemetry.tlog`` and / or the live stream
trajectory  a logged vehicle's poses, interpolated at any time (the replay's pose source)
circling    circling segments of a trajectory: detection and circle fit
anchor      re-anchoring a log over the field, and the automatic camera mount
synthetic   an ArduPlane-style flight log written with pymavlink (tests, benchmark, example)
"""

from sim.telemetry.errors import TelemetryError, TelemetryLogError

__all__ = ["TelemetryError", "TelemetryLogError"]
