"""Benchmark of whole runs (scenario runner issue): quick and paper_field, frames not saved.

For each scenario: wall time, simulated seconds per wall second (``rt_factor``), frames per
second and a breakdown by stage (vehicle dynamics, the camera chain's render / remap / isp /
demosaic / segment / observe, fusion, network, recording). The runs use the scenario files as
shipped (their documented trigger rates: paper_field's UAV camera 10 Hz, UGV camera 5 Hz) with
no run directory observers, so the figures are the simulation itself. The camera chains run in
the default ``"windows"`` sensing mode, then the same run in ``"analytic"`` mode (no pixels,
fusion batched at the network's rate: ``analytic_rt_factor``, ``analytic_cpu_ms_per_frame``,
``analytic_sim_s_per_cpu_s``, ``analytic_stage_ms_per_frame``); ``--full-frame`` adds the run
in ``"full_frame"`` mode (``rt_factor_full_frame``...).

``--recorded`` adds, per scenario, what ``angprof run SCENARIO --no-frames`` does (a run
directory in a temporary folder with its observers: the central reference, the recorder with
its CSVs and plots' thumbnails, the telemetry log): ``recorded_rt_factor`` and
``recorded_stage_ms_per_frame`` from its ``summary.json`` (the frame loop), and
``recorded_command_s`` / ``recorded_cpu_s`` for the whole call (planning, the loop, the scores,
profiles and plots written at the end).

What ``rt_factor`` (and ``analytic_rt_factor``) counts: :meth:`sim.runner.Runner.run`, i.e. the
lock-step loop (dynamics, trigger, sensing, fusion, the DDF network) and the network's flush at
the end, with no observer. Not counted: building the runner (``build_s``: JSBSim, the renderer
or the ray scene, and in ``analytic`` mode the vehicle's area table, built once per process),
nor what ``angprof run`` adds around the loop: the central reference and the recorder
(``observations.csv``, ``frames.csv``, the telemetry log) as observers, and at the end the
evaluation against the truth and the plots. ``--end-to-end`` measures that too, for the
analytic mode: ``sim.run.run_scenario`` of the scenario (frames not saved) into a scratch
directory, once with the scenario's outputs and once with ``outputs.plots = false`` and
``outputs.telemetry = false`` (what a sweep would set), as ``analytic_end_to_end`` (``wall_s``,
``cpu_s``, ``rt_factor``, ``sim_s_per_cpu_s``, and ``loop_wall_s``: the loop's own wall time from
``summary.json``) and ``analytic_end_to_end_sweep`` (the same keys).

Usage::

    python benchmarks/bench_run.py [--json] [--duration S] [--only NAME] [--full-frame]
                                   [--recorded] [--end-to-end]

With ``--json`` the last line printed is one JSON object: ``{"quick": {...}, "paper_field":
{...}}``, each with ``rt_factor``, ``fps``, ``wall_s``, ``sim_s``, ``frames``, ``stage_s``,
``cpu_s`` (process CPU time of the run, all threads), ``cpu_ms_per_frame``,
``thread_cpu_ms_per_frame`` (that CPU by thread, :func:`thread_split`: ``main``, ``llvmpipe``,
``ended``: the develop worker, ``other``: OpenCV's and numba's pools), ``sim_s_per_cpu_s``
(simulated seconds per CPU second: on an idle machine with ``n`` cores ``rt_factor`` is at most
``n`` times this), ``device`` (the GL renderer) and ``load_avg_1min`` (before, after).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from sim.plan import plan_run
from sim.runner import Runner
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def thread_cpu_s() -> dict[int, tuple[str, float]]:
    """CPU seconds (user + system) of each live thread of this process: tid -> (name, s).

    Read from ``/proc/self/task`` (Linux); empty elsewhere.
    """
    out = {}
    tck = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tids:
        try:
            comm = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
            f = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[int(tid)] = (comm, (int(f[11]) + int(f[12])) / tck)
    return out


def thread_split(before: dict, after: dict, cpu_s: float) -> dict[str, float]:
    """CPU seconds of a run by thread: ``main`` (render, dynamics, fusion, network),
    ``llvmpipe`` (the rasteriser's threads), ``ended`` (threads that ended within the run: the
    develop worker, whose pool is shut down at the end of :meth:`Runner.run`) and ``other``
    (live threads: OpenCV's and numba's pools)."""
    split = dict.fromkeys(("main", "llvmpipe", "ended", "other"), 0.0)
    for tid, (comm, s) in after.items():
        d = s - before.get(tid, (comm, 0.0))[1]
        key = ("main" if tid == os.getpid() else "llvmpipe" if comm.startswith("llvmpipe")
               else "other")
        split[key] += d
    split["ended"] = max(0.0, cpu_s - sum(split.values()))
    return split


def bench(name: str, duration: float | None, sensing: str = "windows") -> dict:
    """Run one shipped scenario and return its figures."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    t0 = time.perf_counter()
    runner = Runner(plan_run(sc), [], keep_images=False, sensing=sensing)
    build_s = time.perf_counter() - t0
    load0 = os.getloadavg()[0]
    threads0 = thread_cpu_s()
    c0 = time.process_time()
    try:
        res = runner.run(duration)
    finally:
        cpu_s = time.process_time() - c0
        by_thread = thread_split(threads0, thread_cpu_s(), cpu_s)
        device = runner.scene.renderer_string if runner.scene is not None else "none (analytic)"
        runner.close()
    return {
        "sensing": sensing,
        "cpu_s": cpu_s,
        "cpu_ms_per_frame": 1e3 * cpu_s / max(res.frames, 1),
        "thread_cpu_ms_per_frame": {k: 1e3 * v / max(res.frames, 1) for k, v in by_thread.items()},
        "sim_s_per_cpu_s": res.sim_s / cpu_s,
        "load_avg_1min": [load0, os.getloadavg()[0]],
        "sim_s": res.sim_s,
        "wall_s": res.wall_s,
        "build_s": build_s,
        "rt_factor": res.sim_s / res.wall_s,
        "frames": res.frames,
        "fps": res.frames / res.wall_s,
        "stage_s": res.stage_s,
        "stage_ms_per_frame": {k: 1e3 * v / max(res.frames, 1) for k, v in res.stage_s.items()},
        "device": device,
    }


def run_command(name: str, duration: float | None, sensing: str = "windows",
                sweep: bool = False) -> dict:
    """``sim.run.run_scenario`` of a shipped scenario into a scratch run directory.

    What ``angprof run SCENARIO --no-frames [--sensing MODE]`` does: the observers (central
    reference, recorder, telemetry), the scores, profiles and plots at the end. ``sweep`` turns
    off ``outputs.plots`` and ``outputs.telemetry``, as a batch sweep would.
    """
    import tempfile

    from sim.batch.resolve import scenario_toml
    from sim.run import run_scenario

    path = ROOT / "scenarios" / f"{name}.toml"
    with tempfile.TemporaryDirectory(prefix=f"bench-run-{name}-") as tmp:
        if sweep:
            sc = load_scenario(path).replaced(**{"outputs": {"plots": False, "telemetry": False}})
            path = Path(tmp) / f"{name}.toml"
            path.write_text(scenario_toml(sc))  # as a batch writes a run's scenario
        w0, c0 = time.perf_counter(), time.process_time()
        summary, _ = run_scenario(path, out=Path(tmp) / "run", duration=duration,
                                  save_frames=False, sensing=sensing)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    timing = summary["timing"]
    frames = max(int(summary["frames"]), 1)
    sim_s = float(summary["sim_s"])
    return {"wall_s": wall, "cpu_s": cpu, "rt_factor": sim_s / wall, "sim_s_per_cpu_s": sim_s / cpu,
            "loop_wall_s": float(timing["wall_s"]), "loop_rt_factor": float(timing["rt_factor"]),
            "loop_fps": float(timing["fps"]), "sim_s": sim_s,
            "loop_stage_ms_per_frame": {k: 1e3 * v / frames for k, v in timing["stage_s"].items()},
            "plots": not sweep, "telemetry": not sweep}


def _print_stages(ms_per_frame: dict[str, float]) -> None:
    for k, v in ms_per_frame.items():
        print(f"    {k:10s} {v:8.2f} ms/frame")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per scenario (default: the scenario's own)")
    ap.add_argument("--only", choices=("quick", "paper_field"), default=None)
    ap.add_argument("--full-frame", action="store_true",
                    help="also run each scenario in full-frame sensing mode")
    ap.add_argument("--recorded", action="store_true",
                    help="also run each scenario as `angprof run --no-frames` does")
    ap.add_argument("--end-to-end", action="store_true",
                    help="also time `angprof run`'s whole work in analytic mode (recording, "
                         "evaluation, plots)")
    args = ap.parse_args(argv)
    out = {}
    load = os.getloadavg()[0]
    for name in ("quick", "paper_field"):
        if args.only and name != args.only:
            continue
        modes = ["windows"] + (["full_frame"] if args.full_frame else []) + ["analytic"]
        for mode in modes:
            r = bench(name, args.duration, mode)
            if mode == "windows":
                out[name] = r
            else:
                for key in ("rt_factor", "fps", "wall_s", "cpu_ms_per_frame", "sim_s_per_cpu_s",
                            "stage_ms_per_frame", "thread_cpu_ms_per_frame"):
                    if mode == "analytic":
                        out[name][f"analytic_{key}"] = r[key]
                    else:
                        out[name][f"{key}_full_frame"] = r[key]
            print(f"{name:12s} {mode:10s} sim {r['sim_s']:7.1f} s  wall {r['wall_s']:7.1f} s  "
                  f"rt {r['rt_factor']:6.2f}x  {r['fps']:6.1f} frames/s  CPU "
                  f"{r['cpu_ms_per_frame']:6.1f} ms/frame", flush=True)
            _print_stages(r["stage_ms_per_frame"])
            print("    CPU by thread: " + ", ".join(
                f"{k} {v:.2f}" for k, v in r["thread_cpu_ms_per_frame"].items()) + " ms/frame")
        if args.recorded:
            r = run_command(name, args.duration)
            out[name].update({
                "recorded_rt_factor": r["loop_rt_factor"], "recorded_fps": r["loop_fps"],
                "recorded_wall_s": r["loop_wall_s"], "recorded_command_s": r["wall_s"],
                "recorded_cpu_s": r["cpu_s"],
                "recorded_stage_ms_per_frame": r["loop_stage_ms_per_frame"]})
            print(f"{name:12s} recorded   rt {r['loop_rt_factor']:6.2f}x  loop "
                  f"{r['loop_wall_s']:7.1f} s  whole command {r['wall_s']:7.1f} s "
                  f"(CPU {r['cpu_s']:7.1f} s)", flush=True)
            _print_stages(r["loop_stage_ms_per_frame"])
        if args.end_to_end:
            for key, sweep in (("analytic_end_to_end", False), ("analytic_end_to_end_sweep", True)):
                e = run_command(name, args.duration, "analytic", sweep)
                out[name][key] = e
                print(f"{name:12s} {key:26s} wall {e['wall_s']:7.1f} s (loop "
                      f"{e['loop_wall_s']:.1f} s)  CPU {e['cpu_s']:7.1f} s  rt "
                      f"{e['rt_factor']:6.2f}x", flush=True)
    out["load_avg_1min"] = [load, os.getloadavg()[0]]
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
