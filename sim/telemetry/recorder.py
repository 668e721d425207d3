"""The telemetry observer of a run: each vehicle's MAVLink messages into ``telemetry.tlog``
and / or a live connection.

It only receives plain data from the runner (the frozen :class:`~sim.plan.RunPlan` at start,
states, frames and dropped pulses as they happen); the tlog timestamp of each record is the
run's clock when it was sent (a frame's CAMERA_* messages are sent when the frame is
developed, with the trigger timestamp inside).
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

from sim.telemetry.encode import TelemetryRates, VehicleInfo, VehicleTelemetry
from sim.telemetry.live import LiveSender
from sim.telemetry.tlog import TlogWriter

#: The tlog's name in a run directory.
TLOG_NAME = "telemetry.tlog"


class TelemetryRecorder:
    """Run observer writing / sending telemetry.

    Parameters
    ----------
    tlog : path-like or None
        The ``.tlog`` to write (None: none).
    live : LiveSender or None
    rates : TelemetryRates
    """

    def __init__(self, tlog: str | os.PathLike | None = None, live: LiveSender | None = None,
                 rates: TelemetryRates | None = None) -> None:
        self.path = Path(tlog) if tlog is not None else None
        self.live = live
        self.rates = rates or TelemetryRates()
        self._writer: TlogWriter | None = None
        self._enc: dict[str, VehicleTelemetry] = {}
        self.now = 0.0

    def on_start(self, plan) -> None:
        for v in plan.vehicles:
            info = VehicleInfo(v.name, int(v.node_id), v.kind, v.mount.cam_to_body,
                               v.mount.lever_arm_body,
                               1e3 * float(v.camera.fx) * v.camera.pixel_size_m,
                               plan.wind_enu if v.kind == "uav" else (0.0, 0.0, 0.0))
            self._enc[v.name] = VehicleTelemetry(info, plan.enu_frame, plan.epoch_usec,
                                                 self.rates)
        if self.path is not None:
            self._writer = TlogWriter(self.path)

    def _out(self, records) -> None:
        if self._writer is not None:
            self._writer.write(records)
        if self.live is not None:
            self.live.send(self.now, records)

    def on_state(self, vehicle: str, state) -> None:
        self.now = max(self.now, float(state.t))
        self._out(self._enc[vehicle].state(state))

    def on_frame(self, frame) -> None:
        ev = frame.event
        self._out(self._enc[frame.vehicle].frame_taken(self.now, ev.seq, ev.pulse_index,
                                                       ev.t_stamp, frame.cam_to_enu))

    def on_dropped(self, vehicle: str, pulse_index: int, t_trigger: float) -> None:
        self._out(self._enc[vehicle].pulse_dropped(self.now, pulse_index, t_trigger))

    def _close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        if self.live is not None:
            self.live.close()

    def on_finish(self, result) -> None:
        self._close()

    def on_abort(self, reason: str, sim_s: float) -> None:
        self._close()

    def summary(self) -> dict:
        """Messages sent per vehicle and type (the ``telemetry`` entry of summary.json)."""
        total: Counter = Counter()
        per = {}
        for name, enc in self._enc.items():
            per[name] = {"system": enc.info.system, "messages": dict(sorted(enc.counts.items()))}
            total.update(enc.counts)
        out = {"file": TLOG_NAME if self.path is not None else None,
               "rates_hz": {"heartbeat": self.rates.heartbeat_hz,
                            "attitude": self.rates.attitude_hz,
                            "position": self.rates.position_hz,
                            "local": self.rates.local_hz},
               "vehicles": per, "messages": dict(sorted(total.items()))}
        if self.live is not None:
            out["live"] = {"connection": self.live.connection, "loopback": self.live.loopback,
                           "sent": self.live.sent, "send_errors": self.live.errors}
        return out
