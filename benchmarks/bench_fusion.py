"""Benchmark of the fusion core (issue 2, section 7): recovery and ingestion.

For icosphere levels 3..6 (N = 642, 2562, 10242, 40962) with 5000 random barycentric
observations: median seconds over ``--runs`` runs of a full recovery (mean + all marginal
variances + log-determinant, i.e. ``AngularProfile.estimate()``; the symbolic analysis is done
once per mesh and reported apart), the dense numpy reference (``inv``, mean and diagonal) for
N <= 2562 (and 10242 with ``--full``), their ratio, and ingestion rates of 1e6 nearest-node and
1e6 barycentric observations at N = 2562.

Usage::

    python benchmarks/bench_fusion.py [--json] [--full] [--runs 3]

With ``--json`` the last printed line is one JSON object with the keys ``recover_s``,
``dense_s``, ``ratio_dense_over_ours`` (objects keyed by N as a string, seconds / ratio),
``ingest_node_per_s``, ``ingest_bary_per_s`` and the breakdowns ``symbolic_s``, ``factor_s``,
``solve_s``, ``variances_s``, ``nnz_L``, ``max_rel_err_vs_dense``, ``recover_cpu_s`` (process
CPU time of the same recovery: less sensitive to other load on the machine) and
``load_avg_1min`` (before, after).

``ingest_node_cpu_per_s`` / ``ingest_bary_cpu_per_s``: the same ingestion rates in process CPU
time; ``observe_small_cpu_us``: process CPU microseconds per :meth:`AngularProfile.observe` call
of ``--small`` (default 4) barycentric observations at N = 2562, the size of one frame's batch
(median over 2000 calls), where the per-call overhead (validation, the observation statistics)
dominates.

``rc_auto_s`` (keyed by N, icosphere levels ``--rc-levels``, default 3 and 4, with ``--rc-obs``
barycentric observations, default 3000): median seconds of :func:`fusion.choose_rc` (type-II
maximum likelihood of the consistency scale over 12 decades: grid, then root of the derivative),
with ``rc_auto_cpu_s``, ``rc_auto_evaluations`` (factorisations), ``rc_auto_over_recover`` (its
time over one ``estimate()`` of the same profile, measured in the same run) and ``rc_auto_rc``
(the chosen rc). Its profiles use their own generator (``--seed`` + 1), so the figures above do
not change.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np

from fusion import AngularProfile, choose_rc, icosphere


def _random_directions(rng: np.random.Generator, m: int) -> np.ndarray:
    d = rng.standard_normal((m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _profile(level: int, n_obs: int, rng: np.random.Generator) -> AngularProfile:
    p = AngularProfile(icosphere(level), n=1, rc=0.05)
    d = _random_directions(rng, n_obs)
    z = np.sin(3 * d[:, 0]) + 0.1 * rng.standard_normal(n_obs)
    p.observe(d, z, 0.01)
    return p


def _median_time(fn, runs: int, clock=time.perf_counter) -> tuple[float, object]:
    times = []
    out = None
    for _ in range(runs):
        t = clock()
        out = fn()
        times.append(clock() - t)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--full", action="store_true", help="also run the dense reference at 10242")
    ap.add_argument("--runs", type=int, default=3, help="runs per median (default 3)")
    ap.add_argument("--levels", type=int, nargs="+", default=[3, 4, 5, 6])
    ap.add_argument("--n-obs", type=int, default=5000)
    ap.add_argument("--ingest", type=int, default=1_000_000, help="observations per ingestion")
    ap.add_argument("--small", type=int, default=4,
                    help="observations per call of the small-batch figure")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rc-levels", type=int, nargs="*", default=[3, 4])
    ap.add_argument("--rc-obs", type=int, default=3000, help="observations per rc_auto profile")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    # warm-up: numba compilation (or cache load) outside every timing
    warm = _profile(1, 20, rng)
    warm.estimate()

    res: dict[str, dict[str, float]] = {
        k: {}
        for k in (
            "recover_s",
            "dense_s",
            "ratio_dense_over_ours",
            "symbolic_s",
            "factor_s",
            "solve_s",
            "variances_s",
            "nnz_L",
            "max_rel_err_vs_dense",
            "recover_cpu_s",
        )
    }
    load_before = os.getloadavg()[0]
    for level in args.levels:
        p = _profile(level, args.n_obs, rng)
        N = p.mesh.N
        key = str(N)
        t = time.perf_counter()
        rec = p.pattern.recovery  # symbolic analysis, once per mesh
        res["symbolic_s"][key] = time.perf_counter() - t
        res["nnz_L"][key] = rec.nnz_L
        t_rec, est = _median_time(p.estimate, args.runs)
        res["recover_s"][key] = t_rec
        res["recover_cpu_s"][key], _ = _median_time(p.estimate, args.runs, time.process_time)
        res["factor_s"][key], f = _median_time(p.factor, args.runs)
        res["solve_s"][key], _ = _median_time(lambda f=f, y=p.y: f.solve(y), args.runs)
        res["variances_s"][key], _ = _median_time(
            lambda p=p: p.factor().marginal_variances(), args.runs
        )
        res["variances_s"][key] -= res["factor_s"][key]
        print(
            f"N={N:6d}  recover {t_rec:8.4f} s  (factor {res['factor_s'][key]:.4f}, solve "
            f"{res['solve_s'][key]:.4f}, variances {res['variances_s'][key]:.4f}; symbolic "
            f"{res['symbolic_s'][key]:.3f} s once, nnz(L) {rec.nnz_L}; process CPU "
            f"{res['recover_cpu_s'][key]:.4f} s)",
            flush=True,
        )
        if N <= 2562 or (args.full and N <= 10242):
            D = p.Y.toarray()

            def dense(D=D, y=p.y):
                P = np.linalg.inv(D)
                return P @ y, np.diag(P).copy()

            t_d, (mean_d, var_d) = _median_time(dense, args.runs if N <= 2562 else 1)
            err = max(
                float(np.max(np.abs(est.var.ravel() - var_d) / np.abs(var_d))),
                float(np.max(np.abs(est.mean.ravel() - mean_d)) / np.max(np.abs(mean_d))),
            )
            res["dense_s"][key] = t_d
            res["ratio_dense_over_ours"][key] = t_d / t_rec
            res["max_rel_err_vs_dense"][key] = err
            print(
                f"          dense inv {t_d:8.4f} s  ratio dense/ours {t_d / t_rec:8.1f}  "
                f"max rel err {err:.1e}",
                flush=True,
            )

    # ingestion at N = 2562 (level 4)
    m = args.ingest
    d = _random_directions(rng, m)
    z = rng.standard_normal(m)
    rates = {}
    mesh4 = icosphere(4)
    for method in ("nearest", "barycentric"):
        p = AngularProfile(mesh4, n=1, rc=0.05)
        p.observe(d[:1000], z[:1000], 1.0, method=method)  # warm-up (kernels, locate tables)

        def locate(method=method):
            return mesh4.nearest(d) if method == "nearest" else mesh4.locate(d)

        t_l, located = _median_time(locate, args.runs)
        if method == "nearest":
            p.observe_nodes(located[:10], z[:10], 1.0)

            def ingest(p=p, nodes=located):
                p.observe_nodes(nodes, z, 1.0)
        else:
            cells, w = located
            p.observe_cells(cells[:10], w[:10], z[:10], 1.0)

            def ingest(p=p, cells=cells, w=w):
                p.observe_cells(cells, w, z, 1.0)

        def both(p=p, method=method):
            p.observe(d, z, 1.0, method=method)

        t_i, _ = _median_time(ingest, args.runs)
        rates[method + "_cpu"] = m / _median_time(ingest, args.runs, time.process_time)[0]
        t_b, _ = _median_time(both, args.runs)
        rates[method] = m / t_i
        rates[method + "_locate"] = m / t_l
        rates[method + "_with_locate"] = m / t_b
        print(f"ingest {method:12s} {m / t_i:12.3e} obs/s  ({t_i:.3f} s for {m}); locate "
              f"{m / t_l:.3e} dirs/s; observe(directions) {m / t_b:.3e} obs/s", flush=True)
    ps = AngularProfile(mesh4, n=1, rc=0.05)
    ds, zs = d[:args.small], z[:args.small]
    ps.observe(ds, zs, 1.0)
    calls = 2000
    c0 = time.process_time()
    for _ in range(calls):
        ps.observe(ds, zs, 1.0)
    small_us = 1e6 * (time.process_time() - c0) / calls
    print(f"observe() of {args.small} barycentric observations at N = {mesh4.N}: "
          f"{small_us:.1f} us CPU a call", flush=True)
    rc_res: dict[str, dict[str, float]] = {
        k: {} for k in ("rc_auto_s", "rc_auto_cpu_s", "rc_auto_evaluations",
                        "rc_auto_over_recover", "rc_auto_rc")
    }
    rc_rng = np.random.default_rng(args.seed + 1)
    for level in args.rc_levels:
        p = _profile(level, args.rc_obs, rc_rng)
        key = str(p.mesh.N)
        choose_rc(p)  # warm-up (symbolic analysis of this mesh)
        t_rc, choice = _median_time(lambda p=p: choose_rc(p), args.runs)
        rc_res["rc_auto_s"][key] = t_rc
        rc_res["rc_auto_cpu_s"][key], _ = _median_time(
            lambda p=p: choose_rc(p), args.runs, time.process_time
        )
        t_est, _ = _median_time(p.estimate, args.runs)
        rc_res["rc_auto_over_recover"][key] = t_rc / t_est
        rc_res["rc_auto_evaluations"][key] = choice.evaluations
        rc_res["rc_auto_rc"][key] = float(choice.rc)
        print(f"rc auto N={p.mesh.N:6d}  {t_rc:8.4f} s  (process CPU "
              f"{rc_res['rc_auto_cpu_s'][key]:.4f} s, {choice.evaluations} factorisations, "
              f"{t_rc / t_est:.1f} x one estimate(); rc = {float(choice.rc):.4g}, "
              f"sd(log rc) = {choice.log_scale_sd:.3f})", flush=True)
    out = {
        **res,
        **rc_res,
        "ingest_node_per_s": rates["nearest"],
        "ingest_bary_per_s": rates["barycentric"],
        "ingest_node_cpu_per_s": rates["nearest_cpu"],
        "ingest_bary_cpu_per_s": rates["barycentric_cpu"],
        "observe_small_cpu_us": small_us,
        "locate_nearest_per_s": rates["nearest_locate"],
        "locate_bary_per_s": rates["barycentric_locate"],
        "observe_dirs_node_per_s": rates["nearest_with_locate"],
        "observe_dirs_bary_per_s": rates["barycentric_with_locate"],
        "n_obs": args.n_obs,
        "runs": args.runs,
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "cpus": os.cpu_count(),
        "load_avg_1min": [load_before, os.getloadavg()[0]],
    }
    print(f"1-min load average before/after: {load_before:.2f} / {os.getloadavg()[0]:.2f}")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
