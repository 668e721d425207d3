"""The run directory: a :class:`~sim.runner.RunObserver` that records a run.

Scores come from :func:`sim.evaluate.score_run` and the reference from
:class:`sim.reference.CentralFusion`; this module only writes.

Layout::

    RUN/
      scenario.resolved.json     every scenario value, defaults included
      summary.json               complete flag, metrics, timings (written first as incomplete)
      frames.csv                 one row per trigger pulse handled (seq, times, pose, dropped)
      observations.csv           one row per object observation (fused or flagged)
      frames/                    raw Bayer and RGB PNGs every ``frames_every`` frames
      profiles/OBJECT_fused.h5   the fused profile (DDF node of the first vehicle)
      profiles/OBJECT_VEHICLE.h5 each vehicle's own contribution
      plots/trajectory.png       trajectories and observation positions (paper Fig. 3a)
      plots/views_VEHICLE.png    a mosaic of whole views along the run
      plots/closeups_VEHICLE.png close-ups of each profiled object along the run (Fig. 3b)
      plots/OBJECT_maps.png      fused / per-vehicle maps of mean, sigma, information (Fig. 5)
      plots/rc_evidence.png      with fusion.rc = "auto": evidence against rc per object

``summary.json`` says ``"complete": false`` with a ``"status"`` reason until the run finishes
and every file is written; an interrupted run keeps ``false`` and says why. Files are written
to a temporary name and renamed. Wall-clock fields are confined to ``summary.json``'s
``timing`` object (and ``wall_s``), so two runs of the same seed give byte-identical files
otherwise.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionError
from fusion.io import remove_stale_temporaries, save_profile, write_atomic
from sim.chain import IMAGE_EVERY_S, CameraFrame
from sim.evaluate import memo_true_area, score_run
from sim.plan import RunPlan
from sim.reference import CentralFusion
from sim.runner import NullObserver, RunResult

#: frames.csv columns; a dropped pulse gets a row with ``dropped = 1`` and only its vehicle,
#: pulse index and trigger time; a delivered frame has ``dropped = 0``.
FRAME_FIELDS = ("vehicle", "seq", "pulse_index", "t_trigger", "t_stamp", "t_exposure_start",
                "exposure_s", "cam_x", "cam_y", "cam_z", "qw", "qx", "qy", "qz", "dropped",
                "n_observations", "n_unassociated", "n_ambiguous")
#: Minimum time between two thumbnails of the views mosaic, and between two close-ups of one
#: object from one vehicle (s): the period of the whole frames the chains render for them.
THUMB_EVERY_S = IMAGE_EVERY_S
#: Side of a close-up tile (px).
CLOSEUP_PX = 96
OBS_FIELDS = ("vehicle", "frame_seq", "t_trigger", "object", "kind", "area_m2", "variance_m4",
              "range_m", "pixel_area", "azimuth_deg", "elevation_deg", "dir_x", "dir_y", "dir_z",
              "cut_by_border", "occluded", "ambiguous", "fused", "outside_model",
              "true_area_m2")


def _json(obj: Any) -> str:
    def fix(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {str(k): fix(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [fix(x) for x in v]
        if isinstance(v, np.generic):
            return fix(v.item())
        return v

    return json.dumps(fix(obj), indent=2, sort_keys=True) + "\n"


def _quat(r: np.ndarray) -> tuple[float, float, float, float]:
    from vehicles.frames import matrix_to_quaternion

    q = matrix_to_quaternion(r)
    return tuple(float(x) for x in q)  # type: ignore[return-value]


class RunDirectory(NullObserver):
    """Records a run into ``out_dir`` (see the module notes).

    Parameters
    ----------
    out_dir : path-like
    central : CentralFusion
        The reference observer (also registered with the runner, before this one).
    frames_every : int
        Save the images of every k-th frame of each camera (0: none).
    plots : bool
        Write the PNG plots.
    sections : dict of str -> callable, optional
        Extra ``summary.json`` entries, each computed when the run finishes (telemetry,
        replay).
    """

    def __init__(self, out_dir: str | os.PathLike, central: CentralFusion,
                 frames_every: int = 0, plots: bool = True,
                 sections: dict[str, Any] | None = None) -> None:
        self.out = Path(out_dir)
        self.sections = dict(sections or {})
        self.central = central
        self.frames_every = int(frames_every)
        self.plots = plots
        self._frames = io.StringIO()
        self._fw = csv.writer(self._frames, lineterminator="\n")
        self._fw.writerow(FRAME_FIELDS)
        #: observations.csv rows but the last field, and each row's (object id, direction):
        #: the true areas are computed in one batch per object when the file is written.
        self._obs_rows: list[list] = []
        self._obs_dirs: list[tuple[int, np.ndarray]] = []
        self._tracks: dict[str, list[tuple[float, float, float, float]]] = {}
        self._obs_points: dict[str, list[tuple[float, float, float]]] = {}
        self._thumbs: dict[str, list[tuple[float, np.ndarray]]] = {}
        self._crops: dict[tuple[str, str], list[tuple[float, float, float, np.ndarray]]] = {}
        self._count: dict[str, int] = {}
        #: Why ``summary.json`` could not be marked incomplete after an abort (None: it was).
        self.summary_error: Exception | None = None

    # ------------------------------------------------------------------ observer
    def on_start(self, plan: RunPlan) -> None:
        self._plan = plan
        self.out.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(self.out)
        try:
            write_atomic(self.out / "summary.json",
                         _json({"complete": False, "status": "running", "scenario": plan.name}))
        except FusionError:
            # a previous run's summary must not stand for this one
            (self.out / "summary.json").unlink(missing_ok=True)
            raise
        write_atomic(self.out / "scenario.resolved.json", _json(dict(plan.scenario)))
        self._names = {v: k for k, v in plan.ids.objects.items()}
        self._cameras = {v.name: v.camera for v in plan.vehicles}
        self._known = {k.object_id: k for k in plan.known}

    def on_state(self, vehicle: str, state) -> None:
        p = state.p_enu
        self._tracks.setdefault(vehicle, []).append((state.t, float(p[0]), float(p[1]),
                                                     float(p[2])))

    def _observations_csv(self) -> str:
        """``observations.csv``: the rows recorded, each with the analytic projected area of
        its object at its direction (m^2; one ``true_area`` call per object, off the frame
        path: a meshed kind's area is rasterised per direction)."""
        truth = np.zeros(len(self._obs_rows))
        by_object: dict[int, list[int]] = {}
        for i, (oid, _) in enumerate(self._obs_dirs):
            by_object.setdefault(oid, []).append(i)
        for oid, rows in by_object.items():
            shape = self._plan.field.by_id(oid).shape
            truth[rows] = shape.true_area(np.array([self._obs_dirs[i][1] for i in rows]))
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(OBS_FIELDS)
        for row, a in zip(self._obs_rows, truth, strict=True):
            w.writerow([*row, repr(float(a))])
        return buf.getvalue()

    def on_frame(self, frame: CameraFrame) -> None:
        ev = frame.event
        T = frame.cam_to_enu
        q = _quat(T[:3, :3])
        fo = frame.observations
        self._fw.writerow([frame.vehicle, ev.seq, ev.pulse_index, repr(ev.t_trigger),
                           repr(ev.t_stamp), repr(ev.t_exposure_start), repr(ev.exposure_s),
                           *(repr(float(x)) for x in T[:3, 3]), *(repr(x) for x in q), 0,
                           len(fo.observations), len(fo.unassociated), len(fo.ambiguous)])
        profiled = self._plan.profiled
        for o in fo.observations:
            az, el = o.azimuth_elevation
            # repr(float): round-trip exact, and a numpy scalar's repr is not a number
            self._obs_rows.append([frame.vehicle, o.frame_seq, repr(float(o.t_trigger)),
                               self._names.get(o.object_id, o.object_id), o.kind,
                               *(repr(float(v)) for v in (o.area_m2, o.variance_m4, o.range_m,
                                                          o.pixel_area, math.degrees(az),
                                                          math.degrees(el))),
                               *(repr(float(x)) for x in o.direction), int(o.cut_by_border),
                               int(o.occluded), int(o.ambiguous),
                               int(o.fusable and o.object_id in profiled),
                               int(o.outside_model)])
            self._obs_dirs.append((o.object_id, np.asarray(o.direction, dtype=np.float64)))
            if o.fusable:
                self._obs_points.setdefault(frame.vehicle, []).append(tuple(T[:3, 3]))
        k = self._count.get(frame.vehicle, 0)
        self._count[frame.vehicle] = k + 1
        if frame.rgb is not None and self.frames_every and k % self.frames_every == 0:
            import cv2

            _, raw = cv2.imencode(".png", frame.raw)
            _, rgb = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
            stem = f"{frame.vehicle}_{ev.seq:06d}"
            write_atomic(self.out / "frames" / f"{stem}_raw.png", raw.tobytes())
            write_atomic(self.out / "frames" / f"{stem}_rgb.png", rgb.tobytes())
        if frame.rgb is not None and fo.observations:
            th = self._thumbs.setdefault(frame.vehicle, [])
            if not th or ev.t_stamp - th[-1][0] >= THUMB_EVERY_S:
                th.append((ev.t_stamp, frame.rgb[::4, ::4].copy()))
            for o in fo.observations:
                if o.fusable and o.object_id in profiled:
                    self._closeup(frame, o)

    def _closeup(self, frame: CameraFrame, o) -> None:
        """Keep a square crop around an observed object (at most one per THUMB_EVERY_S)."""
        import cv2

        key = (frame.vehicle, self._names.get(o.object_id, str(o.object_id)))
        crops = self._crops.setdefault(key, [])
        t = frame.event.t_stamp  # the chain's clock of whole frames (sim.chain.IMAGE_EVERY_S)
        if crops and t - crops[-1][0] < THUMB_EVERY_S:
            return
        camera = self._cameras[frame.vehicle]
        known = self._known[o.object_id]
        uv, _ = camera.world_to_pixels(np.asarray(known.centre_enu)[None], frame.cam_to_enu)
        half = int(max(16, 1.6 * camera.f_px * known.radius_m / o.range_m))
        u, v = (round(float(x)) for x in uv[0])
        h, w = frame.rgb.shape[:2]
        x0, y0 = max(0, u - half), max(0, v - half)
        x1, y1 = min(w, u + half), min(h, v + half)
        if x1 - x0 < 4 or y1 - y0 < 4:
            return
        tile = cv2.resize(np.ascontiguousarray(frame.rgb[y0:y1, x0:x1]), (CLOSEUP_PX, CLOSEUP_PX),
                          interpolation=cv2.INTER_AREA if half * 2 > CLOSEUP_PX
                          else cv2.INTER_NEAREST)
        az, el = o.azimuth_elevation
        crops.append((t, math.degrees(az), math.degrees(el), tile))

    def on_dropped(self, vehicle: str, pulse_index: int, t_trigger: float) -> None:
        row = [""] * len(FRAME_FIELDS)
        row[0], row[2], row[3] = vehicle, pulse_index, repr(float(t_trigger))
        row[FRAME_FIELDS.index("dropped")] = 1
        self._fw.writerow(row)

    def on_abort(self, reason: str, sim_s: float) -> None:
        """Write what was recorded and mark the summary incomplete with ``reason``.

        Never raises: a file that cannot be written (a full disk) is listed in the summary's
        ``unwritten``; when the summary itself cannot be written, :attr:`summary_error` holds
        the error (the run's caller reports it: the summary may still say ``"running"``).
        """
        unwritten = []
        for name, text in (("frames.csv", self._frames.getvalue),
                           ("observations.csv", self._observations_csv)):
            try:
                write_atomic(self.out / name, text())
            except FusionError as exc:
                unwritten.append(f"{name}: {exc}")
        summary = {"complete": False, "status": "incomplete", "reason": reason,
                   "scenario": self._plan.name, "sim_s": sim_s}
        if unwritten:
            summary["unwritten"] = unwritten
        try:
            write_atomic(self.out / "summary.json", _json(summary))
        except FusionError as exc:
            self.summary_error = exc

    def on_finish(self, result: RunResult) -> None:
        import time

        plan = self._plan
        t0 = time.perf_counter()
        write_atomic(self.out / "frames.csv", self._frames.getvalue())
        write_atomic(self.out / "observations.csv", self._observations_csv())
        scores = score_run(plan, result, self.central)
        for (name, label), (prof, est) in scores.profiles.items():
            save_profile(self.out / "profiles" / f"{name}_{label}.h5", prof, est)
        objects, ddf_diff = scores.objects, scores.ddf_max_rel_diff
        estimates = scores.estimates
        if self.plots:
            self._plots(plan, estimates, scores.rc_choices)
        fps = result.frames / result.wall_s if result.wall_s > 0 else None
        summary = {
            "complete": True,
            "status": "complete",
            "scenario": plan.name,
            "seed": plan.seed,
            "sim_s": result.sim_s,
            "wall_s": result.wall_s,
            "frames": result.frames,
            "dropped_frames": result.dropped,
            "objects": objects,
            "ddf_max_rel_diff": ddf_diff,
            "network": {**result.network, "quiet_at_s": result.quiet_at_s},
            "timing": {
                "wall_s": result.wall_s,
                "rt_factor": result.sim_s / result.wall_s if result.wall_s > 0 else None,
                "fps": fps,
                "stage_s": result.stage_s,
                # after the frame loop: the central reference's fusion, the true areas of
                # observations.csv, the scores, profiles and plots (wall s, to here)
                "finish_s": time.perf_counter() - t0,
            },
            "plans": plan.missions(),
            # per object (also in ``objects``): upper-hemisphere nodes with sigma <= 10 % of the
            # mean truth, the same scored set as the scores (sim.evaluate)
            "coverage": {name: o["coverage"] for name, o in objects.items()
                         if o.get("coverage") is not None},
        }
        summary.update({key: get() for key, get in self.sections.items()})
        if result.decisions:
            summary["decisions"] = list(result.decisions)
            write_atomic(self.out / "plans.csv", _plans_csv(result.decisions))
            if self.plots:
                from sim.coverage import plot_entropy

                pdir = self.out / "plots"
                pdir.mkdir(parents=True, exist_ok=True)
                plot_entropy({v: list(e) for v, e in result.entropy.items()},
                             pdir / "entropy.png", title=f"{plan.name}: entropy of each node's "
                             "fused profiles")
        write_atomic(self.out / "summary.json", _json(summary))

    # ------------------------------------------------------------------ pictures
    def _plots(self, plan: RunPlan, estimates, rc_choices=None) -> None:
        from fusion.plots import plot_rc_evidence, plot_sphere_maps

        pdir = self.out / "plots"
        pdir.mkdir(parents=True, exist_ok=True)
        if rc_choices:
            plot_rc_evidence(rc_choices, pdir / "rc_evidence.png")
        self._trajectory(plan, pdir / "trajectory.png")
        for vehicle, thumbs in self._thumbs.items():
            self._mosaic(vehicle, thumbs, pdir / f"views_{vehicle}.png")
        for vehicle in sorted({v for v, _ in self._crops}):
            self._closeups(vehicle, pdir / f"closeups_{vehicle}.png")
        for name, per in estimates.items():
            if not per:
                continue
            oid = plan.ids.objects[name]
            truth = memo_true_area(plan.field.by_id(oid).shape.true_area)
            if plan.mesh.kind == "ring":
                from fusion.plots import plot_ring

                prof, est = per.get("fused", next(iter(per.values())))
                plot_ring(prof, est, pdir / f"{name}_ring.png", truth=truth, title=name)
            else:
                fused = per.get("fused")
                sig = None
                if fused is not None:
                    sig = float(np.percentile(fused[1].sigma, 95))
                plot_sphere_maps(per, pdir / f"{name}_maps.png", truth=truth, sigma_max=sig,
                                 title=f"{name}: projected area (m²)")

    def _trajectory(self, plan: RunPlan, path: Path) -> None:
        from fusion.plots import _plt, save_figure

        plt = _plt()
        fig, ax = plt.subplots(figsize=(7, 7))
        for o in plan.field.objects:
            c = o.position_enu
            style = {"square": ("s", "0.3"), "cylinder": ("o", "tab:purple"),
                     "vehicle": ("^", "tab:red")}.get(o.shape.kind, (".", "tab:green"))
            ax.plot(c[0], c[1], style[0], color=style[1], ms=5)
        for vehicle, pts in self._tracks.items():
            a = np.asarray(pts)
            ax.plot(a[:, 1], a[:, 2], lw=1, label=f"{vehicle} track")
            obs = np.asarray(self._obs_points.get(vehicle, []))
            if obs.size:
                ax.plot(obs[:, 0], obs[:, 1], ".", ms=2, label=f"{vehicle} observations")
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.legend(fontsize=8, loc="upper right")
        ax.set_title(f"{plan.name}: trajectories and observation positions")
        fig.tight_layout()
        save_figure(fig, path, dpi=110)

    def _closeups(self, vehicle: str, path: Path, n: int = 10) -> None:
        """Paper Fig. 3b: one row per object, crops along the run labelled with the view."""
        import cv2

        rows = []
        for (veh, name), crops in sorted(self._crops.items()):
            if veh != vehicle or not crops:
                continue
            pick = np.linspace(0, len(crops) - 1, min(n, len(crops))).round().astype(int)
            tiles = []
            for i in pick:
                _t, az, el, tile = crops[i]
                tile = tile.copy()
                cv2.putText(tile, f"az {az:.0f} el {el:.0f}", (2, CLOSEUP_PX - 4),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 255, 0), 1, cv2.LINE_AA)
                tiles.append(tile)
            while len(tiles) < n:
                tiles.append(np.zeros_like(tiles[0]))
            label = np.zeros((CLOSEUP_PX, 90, 3), np.uint8)
            cv2.putText(label, name[:12], (2, CLOSEUP_PX // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        (255, 255, 255), 1, cv2.LINE_AA)
            rows.append(np.hstack([label, *tiles]))
        if rows:
            _, buf = cv2.imencode(".png", cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))
            write_atomic(path, buf.tobytes())

    def _mosaic(self, vehicle: str, thumbs, path: Path, n: int = 12) -> None:
        import cv2

        if not thumbs:
            return
        pick = np.linspace(0, len(thumbs) - 1, min(n, len(thumbs))).round().astype(int)
        tiles = []
        for i in pick:
            t, img = thumbs[i]
            img = np.ascontiguousarray(img)
            cv2.putText(img, f"t={round(t, 1) + 0.0:.1f}s", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (255, 255, 0), 1, cv2.LINE_AA)
            tiles.append(img)
        cols = 4
        h, w = tiles[0].shape[:2]
        while len(tiles) % cols:
            tiles.append(np.zeros((h, w, 3), np.uint8))
        rows = [np.hstack(tiles[r * cols:(r + 1) * cols]) for r in range(len(tiles) // cols)]
        _, buf = cv2.imencode(".png", cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))
        write_atomic(path, buf.tobytes())


PLANS_COLUMNS = ("t", "vehicle", "kind", "reason", "candidates", "rejected", "intentions",
                 "label", "target", "radius", "height", "elevation_deg", "cost_s",
                 "predicted_gain", "predicted_rate", "realised_gain", "t_end", "decision_cpu_s")


def _plans_csv(decisions) -> str:
    """``plans.csv``: one row per decision (orbit fields flattened)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PLANS_COLUMNS)
    for d in decisions:
        o = d["orbit"]
        row = {**d, "target": o["target"], "radius": o["radius"], "height": o["height"],
               "elevation_deg": o["elevation_deg"], "cost_s": o["cost_s"]}
        w.writerow(["" if row[k] is None else row[k] for k in PLANS_COLUMNS])
    return buf.getvalue()
