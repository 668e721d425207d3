"""Replay of a MAVLink telemetry log through the camera and estimation pipeline.

The log's vehicles replace the simulated ones: each becomes a
:class:`~sim.poses.ScriptedPoses` reading its interpolated poses
(:class:`sim.telemetry.trajectory.Trajectory`), and a camera whose log has CAMERA_TRIGGER /
CAMERA_FEEDBACK messages gets those pulses (:class:`LoggedTrigger`); everything else (render,
ISP, segmentation, observations, fusion nodes, the run directory, plots and scores) is the run's
own code, driven by :class:`sim.runner.Runner`.

Steps (:func:`replay_log`): read the log (skipping and counting what is bad), choose the
systems (those whose HEARTBEAT says they are vehicles, or ``system``), extract each one's
track, map it to a scenario vehicle of its kind (the one with its node id first), find the
circling segments, anchor the log over the field (:mod:`sim.telemetry.anchor`), choose the
mount, then run.

Clock: the replay's ``t = 0`` is, over the replayed systems, the earliest of: a system's boot
time when its first active sample (UAV: :data:`~sim.telemetry.circling.AIRBORNE_H` above the
ground; UGV: the first sample) comes within a second of it (a project log, whose boot is the
scenario's epoch, so it is replayed on its own clock), else the whole Unix second at or before
that first active sample. The default duration runs to the last sample.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sensors.trigger import TriggerConfig, TriggerEvent, TriggerStats
from sim.errors import ScenarioError
from sim.plan import check_scenario
from sim.poses import ScriptedPoses
from sim.run import run_plan, telemetry_observer
from sim.scenario import load_scenario
from sim.telemetry.anchor import Placed, auto_mount, fraction_in_view, place
from sim.telemetry.circling import AIRBORNE_H
from sim.telemetry.dialect import mavlink
from sim.telemetry.errors import TelemetryLogError
from sim.telemetry.tlog import read_tlog
from sim.telemetry.trajectory import Track, extract_track, list_systems

#: Logged pulse times within this of the scenario trigger's schedule (s) are that schedule.
SCHEDULE_MATCH_S = 1e-3
MOUNT_CHOICES = ("auto", "scenario")


class LoggedTrigger:
    """Trigger pulses from a log, with the interface of :class:`~sensors.trigger.HardwareTrigger`.

    When every logged pulse ``k`` is within :data:`SCHEDULE_MATCH_S` of the scenario trigger's
    ``start_s + k / rate_hz`` (a project log), that exact time is the pulse time; otherwise the
    logged timestamp is. The exposure starts ``latency_s`` after the pulse and lasts the
    configured exposure; pulses logged with CAMERA_FEEDBACK flags BADEXPOSURE are dropped.

    Parameters
    ----------
    config : TriggerConfig
    settings : CameraSettings
    pulses : list of (t_stamp, pulse_index, image_index, dropped)
        Times in seconds on the replay clock.
    """

    def __init__(self, config: TriggerConfig, settings, pulses) -> None:
        self.config = config
        self.settings = settings
        self.stats = TriggerStats()
        per = config.period_s
        rows = sorted(pulses, key=lambda r: (r[0], r[1]))
        self.on_schedule = bool(rows) and all(
            abs(config.start_s + k * per - ts) <= SCHEDULE_MATCH_S for ts, k, _, _ in rows)
        exp = self.exposure_s
        self._queue = []
        for ts, k, img, dropped in rows:
            t = config.start_s + k * per if self.on_schedule else ts
            ev = None if dropped else TriggerEvent(int(img), int(k), t, ts, t + config.latency_s,
                                                   exp)
            self._queue.append((t, int(k), ev))
        self._i = 0

    @property
    def exposure_s(self) -> float:
        return self.settings.shutter_s if self.config.mode == 0 else self.config.pulse_width_s

    def advance(self, t_until: float) -> list[TriggerEvent]:
        """The logged pulses with pulse time ``<= t_until`` not yet returned (dropped ones
        counted in :attr:`stats`)."""
        out = []
        q = self._queue
        while self._i < len(q) and q[self._i][0] <= t_until:
            _, k, ev = q[self._i]
            self._i += 1
            self.stats.n_pulses += 1
            if ev is None:
                self.stats.n_dropped += 1
                self.stats.dropped_pulses.append(k)
            else:
                out.append(ev)
                self.stats.n_frames += 1
        return out


@dataclass
class ReplayInputs:
    """What :func:`prepare_replay` decided (for the run and the report)."""

    scenario: Any
    placed: dict[str, Placed]
    tracks: dict[str, Track]
    triggers: dict[str, list]
    t0_us: int
    duration: float
    report: dict


def _start_us(tr: Track) -> int:
    """Where the replay clock starts for a track: its boot time when it is active within a
    second of it (a project log: the scenario's epoch), else the whole second at or before its
    first active sample."""
    first = int(tr.t_pos[0])
    if tr.kind == "uav":
        up = np.flatnonzero(tr.h - tr.ground_h > AIRBORNE_H)
        if len(up):
            first = int(tr.t_pos[up[0]])
    if 0 <= first - tr.boot_us < 1_000_000:
        return tr.boot_us
    return first // 1_000_000 * 1_000_000


def _choose_systems(log, system: int | None) -> list[int]:
    systems = list_systems(log)
    if system is not None:
        if system not in systems:
            raise TelemetryLogError(f"{log.path}: --system {system}: no messages from that "
                                    f"system (systems in the log: {sorted(systems)})")
        return [system]
    chosen = [s for s, i in systems.items() if i.kind is not None]
    if not chosen:
        seen = ", ".join(f"{s} ({i.type_name})" for s, i in systems.items()) or "none"
        raise TelemetryLogError(f"{log.path}: no system whose HEARTBEAT says it is a vehicle "
                                f"(systems: {seen}); choose one with --system")
    return chosen


def prepare_replay(tlog: str | os.PathLike, scenario_path, system: int | None = None,
                   anchor: str | tuple[float, float] | None = None, mount: str | None = None,
                   seed: int | None = None, duration: float | None = None) -> ReplayInputs:
    """Read the log and decide everything the replay run needs (see the module notes)."""
    log = read_tlog(tlog)
    systems = _choose_systems(log, system)
    scenario = load_scenario(scenario_path)
    if mount is not None and mount not in MOUNT_CHOICES:
        raise ScenarioError(f"--mount {mount!r}: expected one of {', '.join(MOUNT_CHOICES)}")
    infos = list_systems(log)
    tracks_by_sys = {s: extract_track(log, s) for s in systems}
    # map systems to the scenario's vehicles of the same kind (same node id first)
    specs = list(scenario.vehicles)
    free = list(range(len(specs)))
    mapping: dict[int, int] = {}
    for s in systems:
        kind = tracks_by_sys[s].kind
        same = [i for i in free if (specs[i].type == kind)]
        if not same:
            raise ScenarioError(
                f"{scenario.source or '<scenario>'}: no {kind.upper()} left in the scenario for "
                f"MAVLink system {s} of {log.path} (a {infos[s].type_name}); give a scenario "
                f"with one (--scenario) or choose systems with --system")
        pick = next((i for i in same if i + 1 == s), same[0])
        mapping[s] = pick
        free.remove(pick)
    t0_us = min(_start_us(t) for t in tracks_by_sys.values())
    end_s = max(float(t.t_pos[-1] - t0_us) * 1e-6 for t in tracks_by_sys.values())
    if duration is None:
        duration = end_s
    elif duration > end_s + 1e-6:
        raise TelemetryLogError(f"{log.path}: --duration {duration:g} s runs past the end of "
                                f"the log ({end_s:.3f} s after the replay's start)")
    if not (duration > 0 and math.isfinite(duration)):
        raise TelemetryLogError(f"{log.path}: the usable log spans {end_s:.3f} s from its start "
                                "(t = 0 at the first airborne sample); nothing to replay")
    first_obj = scenario.profiled_object_ids()[0]
    target = scenario.object_positions()[first_obj]
    placed, tracks, triggers = {}, {}, {}
    new_vehicles = []
    report_sys: dict[str, Any] = {}
    mount_report: dict[str, Any] = {}
    plan0 = check_scenario(scenario)
    for s in systems:
        tr = tracks_by_sys[s]
        spec = specs[mapping[s]]
        pl = place(tr, plan0.enu_frame, target[:2], t0_us, anchor)
        placed[spec.id] = pl
        tracks[spec.id] = tr
        d = spec.model_dump(mode="json")
        vp = plan0.vehicle(spec.id)
        if pl.circles and tr.kind == "uav":
            c = max(pl.circles, key=lambda c: c.duration)
            tgt = (c.centre[0], c.centre[1], float(target[2]))
            cam = vp.camera
            seen = fraction_in_view(pl.trajectory, c.t_start, c.t_end, tgt,
                                    vp.mount.cam_to_body, vp.mount.lever_arm_body, cam.fx,
                                    cam.fy, cam.cx, cam.cy, cam.width, cam.height)
            use_auto = mount == "auto" or (mount is None and seen == 0.0)
            if use_auto:
                choice = auto_mount(pl.trajectory, c, tgt, vp.mount.lever_arm_body)
                d["mount"]["side"] = choice.side
                d["mount"]["depression_deg"] = round(math.degrees(choice.depression), 6)
                # the mission is not flown, but the scenario check holds an orbit to the
                # camera that looks at it: a straight leg stands in (nothing to check)
                d["mission"] = {"kind": "arcs", "legs": [{"kind": "straight", "to": [
                    c.centre[0] + 1000.0, c.centre[1] + 1000.0]}]}
                mount_report[spec.id] = {"mode": "auto", "side": choice.side,
                                         "depression_deg": round(math.degrees(
                                             choice.depression), 3),
                                         "line_of_sight_body": [round(x, 4)
                                                                for x in choice.los_body],
                                         "scenario_mount_in_view": round(seen, 4),
                                         "text": choice.describe()}
            else:
                mount_report[spec.id] = {"mode": "scenario", "side": vp.mount.side,
                                         "depression_deg": round(math.degrees(
                                             vp.mount.depression), 3),
                                         "in_view": round(seen, 4)}
        new_vehicles.append((mapping[s], d))
        if tr.camera:
            triggers[spec.id] = [((ts - t0_us) * 1e-6, k, img,
                                  bool(flags == mavlink.CAMERA_FEEDBACK_BADEXPOSURE))
                                 for ts, k, img, flags in tr.camera]
        report_sys[str(s)] = {
            "vehicle": spec.id, "type": infos[s].type_name, "sources": tr.sources,
            "position_samples": len(tr.t_pos), "attitude_samples": len(tr.t_att),
            "camera_pulses": len(tr.camera),
            "frame_times": "log" if tr.camera else
                           f"trigger rate {vp.trigger.rate_hz:g} Hz (no camera messages)",
            "skipped": {k: v for k, v in sorted(tr.skipped.items()) if v},
            "anchor": pl.anchor,
            "circling": [c.to_dict() for c in pl.circles],
        }
    keep = sorted(new_vehicles)
    updates: dict[str, Any] = {"vehicles": [d for _, d in keep], "duration": float(duration)}
    if seed is not None:
        updates["seed"] = seed
    kept_ids = {d["id"] for _, d in keep}
    if scenario.network.links is not None and kept_ids != {v.id for v in specs}:
        updates["network"] = {"links": None}
    sc = scenario.replaced(**updates)
    report = {"log": str(log.path), "log_bytes": log.n_bytes, "messages": len(log.records),
              "skipped": {k: v for k, v in sorted(log.skipped.items()) if v},
              "t0_unix_us": t0_us, "systems": report_sys, "mount": mount_report,
              "systems_in_log": {str(k): v.type_name for k, v in infos.items()}}
    return ReplayInputs(sc, placed, tracks, triggers, t0_us, float(duration), report)


def replay_log(tlog: str | os.PathLike, scenario_path, out: str | os.PathLike | None = None,
               system: int | None = None, anchor=None, mount: str | None = None,
               seed: int | None = None, duration: float | None = None,
               save_frames: bool = True, progress: bool = False, mavlink_conn: str | None = None,
               realtime: bool = False) -> tuple[dict, Path]:
    """Replay ``tlog`` over the scenario's field into a run directory.

    Returns
    -------
    summary : dict
        ``summary.json`` (with a ``replay`` entry: systems, sources, skipped messages and why,
        circling segments, anchor, mount).
    out : Path
    """
    inp = prepare_replay(tlog, scenario_path, system, anchor, mount, seed, duration)
    plan = check_scenario(inp.scenario)
    out_dir = Path(out) if out is not None else Path("runs") / f"replay-{Path(tlog).stem}"
    poses = {name: ScriptedPoses(p.trajectory.state_at, plan.vehicle(name).control_hz)
             for name, p in inp.placed.items()}
    triggers = {name: LoggedTrigger(plan.vehicle(name).trigger, plan.vehicle(name).settings,
                                    pulses)
                for name, pulses in inp.triggers.items()}
    for name, trig in triggers.items():
        inp.report["systems"][next(k for k, v in inp.report["systems"].items()
                                   if v["vehicle"] == name)]["pulses_on_schedule"] = \
            trig.on_schedule
    telemetry = telemetry_observer(inp.scenario, out_dir, mavlink_conn, realtime)
    sections: dict[str, Any] = {"replay": lambda: inp.report}
    if telemetry is not None:
        sections["telemetry"] = telemetry.summary
    return run_plan(plan, out=out_dir, save_frames=save_frames, progress=progress,
                    observers=[telemetry] if telemetry is not None else None, poses=poses,
                    triggers=triggers, sections=sections)


def skipped_total(report: dict) -> Counter:
    """Every skip count of a replay report (log level and per system)."""
    c = Counter(report.get("skipped", {}))
    for s in report.get("systems", {}).values():
        c.update(s.get("skipped", {}))
    return c
