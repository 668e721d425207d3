"""Benchmark of the whole camera chain at 1024 x 768 on a view of the paper field.

    python benchmarks/bench_camera.py [--json] [--frames N] [--msaa 4]
    python benchmarks/bench_camera.py --mosaic orbit.png     # Fig. 3b-like orbit mosaic

Stages per frame: ``render`` (RGB with MSAA + exact id + depth passes, read back), ``remap``
(lens distortion), ``bayer_noise`` (exposure, mosaic, shot/read noise, 8-bit), ``demosaic``,
``segment_observe`` (segmentation and association into area observations). With ``--json`` the
last line printed is one JSON object: ``fps``, ``stage_ms`` (median per stage), ``frame_ms``
(median total), ``width``, ``height``, ``device`` (GL renderer string), ``triangles``, ``msaa``,
``frames``, ``observations_per_frame``, ``cpu_ms_per_frame`` (process CPU time, all threads),
``load_average_1min`` (the machine's load while measuring), ``render_detail_ms`` (colour pass +
MSAA resolve, id/depth pass, read-back, all inside ``render``).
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
from sensors.observe import KnownObject, associate  # noqa: E402
from sensors.render import Scene  # noqa: E402
from sensors.segment import Segmenter  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.world import build_field  # noqa: E402

STAGES = ("render", "remap", "bayer_noise", "demosaic", "segment_observe")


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


def run(frames: int, msaa: int) -> dict:
    field, _ = paper_field()
    scene = Scene(field.render_items(), msaa=msaa)
    cam = CameraModel.xcd_x710cr()
    seg = Segmenter(cam)
    known = [KnownObject(o.object_id, o.shape.kind, o.object_to_enu, o.centre_enu,
                         o.shape.radius_m) for o in field.objects]
    settings = CameraSettings()
    rng = np.random.default_rng(0)
    poses = field_view_poses(frames)
    tri = sum(len(p.faces) for it in field.render_items() for p in it.parts)
    # warm-up: shader compilation, FBOs, remap tables
    scene.render(poses[0], cam)
    rows, n_obs, gl, cpu = [], [], [], []
    for k, pose in enumerate(poses):
        tm: dict[str, float] = {}
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = scene.render(pose, cam, timings=tm)
        t1 = time.perf_counter()
        raw = expose(out.rgb, settings, rng)
        t2 = time.perf_counter()
        rgb = demosaic(raw)
        t3 = time.perf_counter()
        res = associate(seg.segment(rgb), known, pose, cam, t_trigger=k / 15.0, frame_seq=k)
        t4 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        rows.append([tm["render"], tm["remap"], t2 - t1, t3 - t2, t4 - t3, t4 - t0])
        gl.append([tm["gl_colour"], tm["gl_ids"], tm["readback"]])
        n_obs.append(len(res.observations))
    a = np.array(rows) * 1e3
    med = np.median(a, axis=0)
    glm = np.median(np.array(gl) * 1e3, axis=0)
    scene_device = scene.renderer_string
    scene.release()
    return {
        "fps": round(1000.0 / float(np.mean(a[:, -1])), 2),
        "stage_ms": {s: round(float(m), 2) for s, m in zip(STAGES, med[:-1], strict=True)},
        "frame_ms": round(float(med[-1]), 2),
        "cpu_ms_per_frame": round(float(np.median(cpu)) * 1e3, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "render_detail_ms": {k: round(float(v), 2) for k, v in
                             zip(("gl_colour_msaa_resolve", "gl_ids_depth", "readback"), glm,
                                 strict=True)},
        "width": cam.width,
        "height": cam.height,
        "device": scene_device,
        "triangles": int(tri),
        "msaa": msaa,
        "frames": frames,
        "observations_per_frame": round(float(np.mean(n_obs)), 2),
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    p.add_argument("--frames", type=int, default=30, help="frames to time (default 30)")
    p.add_argument("--msaa", type=int, default=4, help="colour-pass samples (default 4)")
    p.add_argument("--mosaic", metavar="PNG", help="write the orbit mosaic PNG and exit")
    args = p.parse_args(argv)
    if args.mosaic:
        print(orbit_mosaic(args.mosaic))
        return 0
    res = run(args.frames, args.msaa)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"device: {res['device']}")
        print(f"{res['width']}x{res['height']}, {res['triangles']} triangles, MSAA {res['msaa']}x")
        for s, v in res["stage_ms"].items():
            print(f"  {s:16s} {v:8.2f} ms")
        for s, v in res["render_detail_ms"].items():
            print(f"    ({s} {v:.2f} ms)")
        print(f"  {'frame':16s} {res['frame_ms']:8.2f} ms  -> {res['fps']:.1f} fps "
              f"(CPU {res['cpu_ms_per_frame']:.1f} ms/frame, load {res['load_average_1min']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
