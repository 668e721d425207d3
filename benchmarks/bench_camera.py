"""Benchmark of the whole camera chain at 1024 x 768 on a view of the paper field.

    python benchmarks/bench_camera.py [--json] [--frames N] [--msaa 4]
    python benchmarks/bench_camera.py --mosaic orbit.png     # Fig. 3b-like orbit mosaic
    python benchmarks/bench_camera.py --windows windows.png  # a frame with its windows outlined

The chain is the run's (:class:`sim.chain.CameraChain`, one frame after another on one thread),
in both sensing modes: ``"windows"`` (the run's default: render, ISP and segmentation only in
windows around the field's known objects) and ``"full_frame"`` (the whole frame, as for saved
frames). Stages per frame: ``render`` (colour pass with MSAA, resolve, read-back), ``remap``
(lens distortion), ``isp`` (exposure, Bayer mosaic, shot/read noise, 8-bit), ``demosaic``,
``segment``, ``observe`` (association into area observations). With ``--json`` the last line
printed is one JSON object: ``fps`` (windows), ``fps_full_frame``, ``stage_ms`` and
``stage_ms_full_frame`` (median per stage), ``frame_ms`` / ``frame_ms_full_frame`` (median
total), ``cpu_ms_per_frame`` / ``cpu_ms_per_frame_full_frame`` (process CPU time, all threads,
median), ``window_fraction`` (mean share of the frame's pixels in windows), ``width``,
``height``, ``device`` (GL renderer string), ``triangles``, ``msaa``, ``frames``,
``observations_per_frame``, ``load_average_1min`` (the machine's load while measuring) and
``render_ids_ms`` (median render time with the id / depth pass, which the chain skips).

``fps_pipelined`` / ``fps_full_frame_pipelined`` (and ``cpu_ms_per_frame_pipelined*``) time the
same frames as the runner processes them (``Runner(pipeline=True)``, its default): each frame is
rendered on the main thread while the previous one is developed (exposure, demosaic,
segmentation, observations) on one worker thread with one numba thread
(:func:`sim.chain.init_develop_worker`); the observations are those of the sequential chain.
``thread_cpu_ms_per_frame_pipelined*`` splits that CPU by thread (``bench_run.thread_split``):
``main`` (rendering's Python and GL calls), ``llvmpipe`` (the rasteriser), ``other`` (the
develop worker, OpenCV's and numba's pools).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sensors.camera import CameraModel, CameraSettings, look_at  # noqa: E402
from sensors.isp import demosaic, expose  # noqa: E402
from sensors.render import Scene  # noqa: E402
from sensors.trigger import HardwareTrigger, TriggerConfig  # noqa: E402
from sim.chain import STAGES, CameraChain  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.world import build_field  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_run import thread_cpu_s, thread_split  # noqa: E402

MODES = ("windows", "full_frame")


def field_view_poses(n: int) -> list[np.ndarray]:
    """Camera poses on a 150 m radius, 100 m high orbit looking at the field centre."""
    poses = []
    for k in range(n):
        a = 2 * math.pi * k / max(n, 1)
        eye = np.array([150.0 * math.cos(a), 150.0 * math.sin(a), 100.0])
        poses.append(look_at(eye, np.array([0.0, -5.0, 0.0])))
    return poses


def paper_field():
    """The field of ``scenarios/paper_field.toml`` and its ids."""
    return build_field(load_scenario(ROOT / "scenarios" / "paper_field.toml"))


def _chain(scene: Scene, field, cam: CameraModel, poses, mode: str):
    """A camera chain at 15 Hz over the field in ``mode`` and one trigger event per pose."""
    settings = CameraSettings()
    trig = HardwareTrigger(TriggerConfig(rate_hz=15.0), settings, np.random.default_rng(1))
    chain = CameraChain("bench", cam, settings, trig, scene, field.known_objects(),
                        np.random.default_rng(0), sensing=mode)
    return chain, trig.advance(len(poses) / 15.0 - 1e-6)


def _time_mode(scene: Scene, field, cam: CameraModel, poses, mode: str) -> dict:
    chain, events = _chain(scene, field, cam, poses, mode)
    chain.process(events[0], poses[0], keep_images=False)  # warm-up: shaders, FBOs, numba
    rows, cpu, n_obs, frac = [], [], [], []
    for ev, pose in zip(events, poses, strict=True):
        before = dict(chain.stage_s)
        c0 = time.process_time()
        t0 = time.perf_counter()
        fr = chain.process(ev, pose, keep_images=False)
        t1 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        rows.append([chain.stage_s[s] - before[s] for s in STAGES] + [t1 - t0])
        n_obs.append(len(fr.observations.observations))
        wins = chain.windows(pose) if mode == "windows" else [(0, 0, cam.width, cam.height)]
        frac.append(sum((w[2] - w[0]) * (w[3] - w[1]) for w in wins) / (cam.width * cam.height))
    a = np.array(rows) * 1e3
    med = np.median(a, axis=0)
    return {"fps": round(1000.0 / float(np.mean(a[:, -1])), 2),
            "stage_ms": {s: round(float(m), 2) for s, m in zip(STAGES, med[:-1], strict=True)},
            "frame_ms": round(float(med[-1]), 2),
            "cpu_ms_per_frame": round(float(np.median(cpu)) * 1e3, 2),
            "observations_per_frame": round(float(np.mean(n_obs)), 2),
            "window_fraction": round(float(np.mean(frac)), 4)}


def _time_pipelined(scene: Scene, field, cam: CameraModel, poses, mode: str) -> dict:
    """The frames rendered on this thread, developed on a worker as the runner does."""
    from concurrent.futures import ThreadPoolExecutor

    from sim.chain import init_develop_worker

    chain, events = _chain(scene, field, cam, poses, mode)
    with ThreadPoolExecutor(max_workers=1, initializer=init_develop_worker) as pool:
        warm = chain.render(poses[0], events[0])  # warm-up: GL on this thread, numba there
        pool.submit(chain.develop, events[0], poses[0], warm, False).result()
        n_obs = []
        threads0 = thread_cpu_s()
        c0, t0 = time.process_time(), time.perf_counter()
        job = None
        for ev, pose in zip(events, poses, strict=True):
            radiance = chain.render(pose, ev)
            if job is not None:
                n_obs.append(len(job.result().observations.observations))
            job = pool.submit(chain.develop, ev, pose, radiance, False)
        n_obs.append(len(job.result().observations.observations))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        threads1 = thread_cpu_s()  # before the pool's worker ends: it is "other" here
    split = thread_split(threads0, threads1, cpu)
    return {"fps": round(len(poses) / wall, 2),
            "cpu_ms_per_frame": round(1e3 * cpu / len(poses), 2),
            "thread_cpu_ms_per_frame": {k: round(1e3 * v / len(poses), 2)
                                        for k, v in split.items()},
            "observations_per_frame": round(float(np.mean(n_obs)), 2)}


def run(frames: int, msaa: int) -> dict:
    field, _ = paper_field()
    scene = Scene(field.render_items(), msaa=msaa)
    cam = CameraModel.xcd_x710cr()
    poses = field_view_poses(frames)
    tri = sum(len(p.faces) for it in field.render_items() for p in it.parts)
    res = {m: _time_mode(scene, field, cam, poses, m) for m in MODES}
    piped = {m: _time_pipelined(scene, field, cam, poses, m) for m in MODES}
    with_ids = []
    for pose in poses[: max(1, frames // 3)]:
        tm: dict[str, float] = {}
        scene.render(pose, cam, timings=tm, ids=True)
        with_ids.append(tm["render"])
    scene_device = scene.renderer_string
    scene.release()
    w, f = res["windows"], res["full_frame"]
    return {
        "fps": w["fps"],
        "fps_full_frame": f["fps"],
        "stage_ms": w["stage_ms"],
        "stage_ms_full_frame": f["stage_ms"],
        "frame_ms": w["frame_ms"],
        "frame_ms_full_frame": f["frame_ms"],
        "cpu_ms_per_frame": w["cpu_ms_per_frame"],
        "cpu_ms_per_frame_full_frame": f["cpu_ms_per_frame"],
        "fps_pipelined": piped["windows"]["fps"],
        "fps_full_frame_pipelined": piped["full_frame"]["fps"],
        "cpu_ms_per_frame_pipelined": piped["windows"]["cpu_ms_per_frame"],
        "cpu_ms_per_frame_full_frame_pipelined": piped["full_frame"]["cpu_ms_per_frame"],
        "thread_cpu_ms_per_frame_pipelined": piped["windows"]["thread_cpu_ms_per_frame"],
        "thread_cpu_ms_per_frame_full_frame_pipelined":
            piped["full_frame"]["thread_cpu_ms_per_frame"],
        "window_fraction": w["window_fraction"],
        "observations_per_frame": w["observations_per_frame"],
        "observations_per_frame_full_frame": f["observations_per_frame"],
        "render_ids_ms": round(float(np.median(with_ids)) * 1e3, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "width": cam.width,
        "height": cam.height,
        "device": scene_device,
        "triangles": int(tri),
        "msaa": msaa,
        "frames": frames,
    }


def orbit_mosaic(path: str, views: int = 8, rows_elev=(15.0, 40.0, 70.0)) -> str:
    """Write a PNG mosaic of the vehicle and a cylinder seen from around an orbit.

    Rows: vehicle at three elevations, then the cylinder at the same elevations; columns:
    ``views`` azimuths around the object (like the paper's Fig. 3b, one row per pass). Each tile
    is a 256 x 192 crop of the full-resolution camera (12 mm lens) aimed at the object from 60 m,
    through the whole chain (render, noise, Bayer, demosaic), with the azimuth/elevation printed.
    """
    import cv2

    field, ids = paper_field()
    scene = Scene(field.render_items())
    cam = CameraModel.xcd_x710cr().with_size(256, 192)
    rng = np.random.default_rng(1)
    tiles = []
    for oid in (ids.objects["vehicle_1"], ids.objects["cylinder_1"]):
        o = field.by_id(oid)
        for el in rows_elev:
            row = []
            for k in range(views):
                az = 360.0 * k / views
                d = np.array([math.cos(math.radians(el)) * math.cos(math.radians(az)),
                              math.cos(math.radians(el)) * math.sin(math.radians(az)),
                              math.sin(math.radians(el))])
                eye = o.centre_enu + 60.0 * (o.object_to_enu[:3, :3] @ d)
                out = scene.render(look_at(eye, o.centre_enu), cam)
                img = demosaic(expose(out.rgb, CameraSettings(), rng))[:, :, ::-1].copy()
                cv2.putText(img, f"{o.shape.kind} az {az:.0f} el {el:.0f}", (4, 14),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
                row.append(img)
            tiles.append(np.hstack(row))
    scene.release()
    mosaic = np.vstack(tiles)
    cv2.imwrite(path, mosaic)
    return path


def windows_picture(path: str, k: int = 3) -> str:
    """Write a PNG of one benchmark view (a kept frame: rendered whole) with the windows the
    ``"windows"`` mode processes outlined in yellow."""
    import cv2

    field, _ = paper_field()
    scene = Scene(field.render_items())
    cam = CameraModel.xcd_x710cr()
    settings = CameraSettings()
    trig = HardwareTrigger(TriggerConfig(rate_hz=15.0), settings, np.random.default_rng(1))
    chain = CameraChain("bench", cam, settings, trig, scene, field.known_objects(),
                        np.random.default_rng(0), keep_images=True, frames_every=1)
    pose = field_view_poses(8)[k]
    ev = trig.advance(0.01)[0]
    fr = chain.process(ev, pose, keep_images=True)
    img = np.ascontiguousarray(fr.rgb[:, :, ::-1])
    wins = chain.windows(pose)
    for x0, y0, x1, y1 in wins:
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 255), 1)
    frac = sum((w[2] - w[0]) * (w[3] - w[1]) for w in wins) / (cam.width * cam.height)
    cv2.putText(img, f"windows: {100 * frac:.1f} % of the pixels, "
                f"{len(fr.observations.observations)} observations", (8, cam.height - 10),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    scene.release()
    cv2.imwrite(path, img)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.add_argument("--frames", type=int, default=30, help="frames to time (default 30)")
    p.add_argument("--msaa", type=int, default=4, help="colour-pass samples (default 4)")
    p.add_argument("--mosaic", metavar="PNG", help="write the orbit mosaic PNG and exit")
    p.add_argument("--windows", metavar="PNG", help="write a frame with its windows and exit")
    args = p.parse_args(argv)
    if args.mosaic:
        print(orbit_mosaic(args.mosaic))
        return 0
    if args.windows:
        print(windows_picture(args.windows))
        return 0
    res = run(args.frames, args.msaa)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"device: {res['device']}")
        print(f"{res['width']}x{res['height']}, {res['triangles']} triangles, MSAA {res['msaa']}x, "
              f"load {res['load_average_1min']}")
        for suffix, label in (("", "windows"), ("_full_frame", "full frame")):
            print(f"{label}:")
            for s, v in res["stage_ms" + suffix].items():
                print(f"  {s:16s} {v:8.2f} ms")
            print(f"  {'frame':16s} {res['frame_ms' + suffix]:8.2f} ms  -> "
                  f"{res['fps' + suffix]:.1f} fps (CPU {res['cpu_ms_per_frame' + suffix]:.1f} "
                  "ms/frame)")
        print(f"pipelined as in a run (render || develop): windows {res['fps_pipelined']:.1f} "
              f"fps, full frame {res['fps_full_frame_pipelined']:.1f} fps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
