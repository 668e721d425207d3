"""Benchmark of the vehicles (simulated seconds per wall-clock second).

Figures:

- ``uav_rt_factor``: the delta_pusher UAV flying a matched orbit (JSBSim at 120 Hz + Python
  autopilot and guidance at 40 Hz), with ``uav.state`` read every control step, as the runner
  does. Target >= 200.
- ``uav_rt_factor_no_state``: the same without reading the state.
- ``jsbsim_bare_rt_factor``: the same model stepped by JSBSim alone, controls fixed at trim.
- ``overhead_ratio``: cost of the UAV over bare JSBSim (target <= 3), the median over
  back-to-back pairs of runs of the ratio of process CPU times (robust to other processes
  loading the machine); ``overhead_ratio_wall`` is ``jsbsim_bare_rt_factor / uav_rt_factor``.
- ``ugv_rt_factor``: the ground vehicle (bicycle at 100 Hz, pure pursuit at 20 Hz, state read
  every control step).

Each figure is the best of ``--repeat`` runs of ``--seconds`` simulated seconds, after the
set-up (trim) which is not timed. Usage: ``python benchmarks/bench_vehicles.py [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time

from vehicles.frames import LocalFrame
from vehicles.guidance import orbit_guidance
from vehicles.paths import circle
from vehicles.uav import UAV
from vehicles.ugv import UGV

FRAME = LocalFrame.from_degrees(-33.9, 151.2, 50.0)


def _uav(read_state: bool, seconds: float) -> tuple[float, float]:
    v, bank = 35.0, math.radians(35.0)
    r = v * v / (9.80665 * math.tan(bank))
    g = orbit_guidance((0.0, 0.0), r, "cw", 212.0, v)
    uav = UAV(FRAME, start=(-r, 0.0, 212.0), guidance=g)
    n = int(seconds / uav.control_dt)
    t0, c0 = time.perf_counter(), time.process_time()
    if read_state:
        for _ in range(n):
            uav.step()
            uav.state  # noqa: B018
    else:
        for _ in range(n):
            uav.step()
    sim = n * uav.control_dt
    return sim / (time.perf_counter() - t0), sim / (time.process_time() - c0)


def _bare(seconds: float) -> tuple[float, float]:
    uav = UAV(FRAME, start=(0.0, 0.0, 212.0))
    fdm = uav.fdm
    n = int(seconds / uav.physics_dt)
    run = fdm.run
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        run()
    sim = n * uav.physics_dt
    return sim / (time.perf_counter() - t0), sim / (time.process_time() - c0)


def _ugv(seconds: float) -> float:
    u = UGV(FRAME, circle((0.0, 0.0), 20.0, "cw"), start=(-20.0, 0.0), heading=0.0)
    n = int(seconds / u.control_dt)
    t0 = time.perf_counter()
    for _ in range(n):
        u.step()
        u.state  # noqa: B018
    return n * u.control_dt / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--seconds", type=float, default=300.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure (best is kept)")
    args = ap.parse_args()
    uav, uav_ns, bare, pairs, pairs_ns = [], [], [], [], []
    for _ in range(args.repeat):  # interleaved, so load changes hit all three alike
        b = _bare(args.seconds)
        u = _uav(True, args.seconds)
        un = _uav(False, args.seconds)
        bare.append(b[0])
        uav.append(u[0])
        uav_ns.append(un[0])
        pairs.append(b[1] / u[1])
        pairs_ns.append(b[1] / un[1])
    ugv = max(_ugv(args.seconds) for _ in range(args.repeat))
    out = {
        "uav_rt_factor": max(uav),
        "uav_rt_factor_no_state": max(uav_ns),
        "jsbsim_bare_rt_factor": max(bare),
        "overhead_ratio": statistics.median(pairs),
        "overhead_ratio_no_state": statistics.median(pairs_ns),
        "overhead_ratio_wall": max(bare) / max(uav),
        "ugv_rt_factor": ugv,
        "physics_hz": 120.0,
        "control_hz": 40.0,
        "simulated_seconds": args.seconds,
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
    for k, v in out.items():
        if not args.json:
            print(f"{k:26s} {v:.1f}" if isinstance(v, float) else f"{k:26s} {v}")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
