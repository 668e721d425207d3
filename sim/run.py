"""Run a scenario file into a run directory (the library form of ``angprof run``)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sim.errors import USER_ERRORS, RunWriteError
from sim.plan import RunPlan, check_scenario
from sim.poses import PoseSource
from sim.recording import RunDirectory
from sim.reference import CentralFusion
from sim.runner import Runner
from sim.scenario import Problem, ScenarioValidationError, load_scenario
from sim.telemetry.encode import TelemetryRates
from sim.telemetry.live import LiveSender
from sim.telemetry.recorder import TLOG_NAME, TelemetryRecorder


def telemetry_observer(scenario, out_dir: Path, mavlink: str | None = None,
                       realtime: bool = False) -> TelemetryRecorder | None:
    """The telemetry observer a run needs: ``out_dir/telemetry.tlog`` when
    ``outputs.telemetry`` is on, a live stream when ``mavlink`` is given (None: neither)."""
    out = scenario.outputs
    if not out.telemetry and mavlink is None:
        return None
    r = out.telemetry_rates
    rates = TelemetryRates(r.heartbeat_hz, r.attitude_hz, r.position_hz, r.local_hz)
    live = LiveSender(mavlink, realtime=realtime) if mavlink is not None else None
    return TelemetryRecorder(out_dir / TLOG_NAME if out.telemetry else None, live, rates)


def run_scenario(
    path: str | os.PathLike,
    out: str | os.PathLike | None = None,
    seed: int | None = None,
    duration: float | None = None,
    save_frames: bool = True,
    progress: bool = False,
    frames_every: int | None = None,
    mavlink: str | None = None,
    realtime: bool = False,
    sensing: str | None = None,
) -> tuple[dict[str, Any], Path]:
    """Load, check, run and record a scenario.

    Parameters
    ----------
    path : path-like
        Scenario TOML.
    out : path-like, optional
        Run directory; default ``runs/NAME-seedSEED`` in the working directory.
    seed, duration : optional
        Overrides of the scenario's values.
    save_frames : bool
        Save frame images as the scenario's ``outputs.frames_every`` says (False: none).
    progress : bool
        Show a progress bar.
    frames_every : int, optional
        Override ``outputs.frames_every`` (ignored when ``save_frames`` is False).
    mavlink : str, optional
        Also send the telemetry live over this pymavlink connection string.
    realtime : bool
        Pace the run at wall-clock speed (with ``mavlink``).
    sensing : {"windows", "full_frame", "analytic"}, optional
        Override the scenario's ``sensing`` (what the camera chains process of each frame).

    Returns
    -------
    summary : dict
        The contents of ``summary.json``.
    out : Path
    """
    scenario = load_scenario(path)
    updates: dict[str, Any] = {}
    if seed is not None:
        updates["seed"] = seed
    if duration is not None:
        updates["duration"] = duration
    if sensing is not None:
        updates["sensing"] = sensing
    if updates:
        try:
            scenario = scenario.replaced(**updates)
        except ScenarioValidationError as exc:  # name the options, not the file's keys
            raise ScenarioValidationError(str(path), [
                Problem(f"--{p.path}" if p.path in updates else p.path, p.value, p.expected)
                for p in exc.problems]) from None
    plan = check_scenario(scenario)
    out_dir = run_directory(plan, out)
    telemetry = telemetry_observer(scenario, out_dir, mavlink, realtime)
    return run_plan(plan, out=out_dir, save_frames=save_frames, progress=progress,
                    frames_every=frames_every,
                    observers=[telemetry] if telemetry is not None else None,
                    sections={"telemetry": telemetry.summary} if telemetry is not None else None)


def run_plan(
    plan: RunPlan,
    out: str | os.PathLike | None = None,
    save_frames: bool = True,
    progress: bool = False,
    frames_every: int | None = None,
    observers: list | None = None,
    poses: Mapping[str, PoseSource] | None = None,
    triggers: Mapping[str, Any] | None = None,
    sections: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], Path]:
    """Run a resolved plan into a run directory (the central reference and the recorder are
    observers; ``observers`` are added after them, ``poses`` replace the vehicles' dynamics,
    ``triggers`` their cameras' triggers; ``sections`` are extra ``summary.json`` entries,
    name -> callable evaluated at the end).

    Returns ``(summary, out)`` as :func:`run_scenario`.
    """
    out_dir = run_directory(plan, out)
    if frames_every is None:
        frames_every = plan.frames_every
    frames_every = frames_every if save_frames else 0
    central = CentralFusion()
    recorder = RunDirectory(out_dir, central, frames_every=frames_every, plots=plan.plots,
                            sections=sections)
    runner = Runner(plan, [central, recorder, *(observers or [])],
                    keep_images=bool(frames_every) or plan.plots, progress=progress, poses=poses,
                    triggers=triggers, frames_every=frames_every)
    try:
        runner.run()
    except USER_ERRORS as exc:
        if recorder.summary_error is None:
            raise
        raise RunWriteError(
            f"{exc}; and {recorder.summary_error}, so {out_dir / 'summary.json'} may still say "
            '"running": the run is incomplete', exit_status=3) from exc
    except KeyboardInterrupt:
        if recorder.summary_error is not None:
            raise RunWriteError(
                f"interrupted, and {recorder.summary_error}, so {out_dir / 'summary.json'} may "
                'still say "running": the run is incomplete', exit_status=3) from None
        raise
    finally:
        runner.close()
    return json.loads((out_dir / "summary.json").read_text()), out_dir


def run_directory(plan: RunPlan, out: str | os.PathLike | None = None) -> Path:
    """The run directory of ``plan``: ``out``, or ``runs/NAME-seedSEED`` (checked to stay in
    ``runs/``), created if needed.

    Raises
    ------
    RunWriteError
        ``out`` exists and is not a directory, the default escapes ``runs/``, or the directory
        cannot be created (the message names it).
    """
    if out is None:
        runs = Path("runs").resolve()
        out_dir = Path("runs") / f"{plan.name}-seed{plan.seed}"
        if runs not in out_dir.resolve().parents:
            raise RunWriteError(f"run name {plan.name!r}: the run directory {out_dir} would lie "
                                "outside runs/; give --out")
    else:
        out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise RunWriteError(f"{out_dir}: exists and is not a directory (expected a run "
                            "directory, new or from an earlier run)")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunWriteError(f"{out_dir}: cannot create the run directory: "
                            f"{exc.strerror or exc}") from None
    return out_dir
