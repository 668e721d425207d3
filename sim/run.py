"""Run a scenario file into a run directory (the library form of ``angprof run``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sim.outputs import CentralFusion, RunDirectory
from sim.runner import Runner
from sim.scenario import check_orbits, load_scenario
from sim.scenario_orbits import planner_orbit_checker


def run_scenario(
    path: str | os.PathLike,
    out: str | os.PathLike | None = None,
    seed: int | None = None,
    duration: float | None = None,
    save_frames: bool = True,
    progress: bool = False,
    frames_every: int | None = None,
    sensing: str = "windows",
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
    sensing : {"windows", "full_frame", "analytic"}
        What the camera chains process of each frame (:mod:`sim.chain`).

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
    if updates:
        scenario = scenario.replaced(**updates)
    check_orbits(scenario, planner_orbit_checker, source=str(path))
    default = Path("runs") / f"{scenario.name}-seed{scenario.seed}"
    out_dir = Path(out) if out is not None else default
    if frames_every is None:
        frames_every = scenario.outputs.frames_every
    frames_every = frames_every if save_frames else 0
    central = CentralFusion()
    recorder = RunDirectory(out_dir, central, frames_every=frames_every,
                            plots=scenario.outputs.plots)
    runner = Runner(scenario, [central, recorder],
                    keep_images=bool(frames_every) or scenario.outputs.plots, progress=progress,
                    sensing=sensing, frames_every=frames_every)
    try:
        runner.run()
    finally:
        runner.close()
    return json.loads((out_dir / "summary.json").read_text()), out_dir
