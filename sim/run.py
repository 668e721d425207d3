"""Run a scenario file into a run directory (the library form of ``angprof run``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sim.plan import check_scenario
from sim.recording import RunDirectory
from sim.reference import CentralFusion
from sim.runner import Runner
from sim.scenario import load_scenario


def run_scenario(
    path: str | os.PathLike,
    out: str | os.PathLike | None = None,
    seed: int | None = None,
    duration: float | None = None,
    save_frames: bool = True,
    progress: bool = False,
    frames_every: int | None = None,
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
    plan = check_scenario(scenario)
    default = Path("runs") / f"{plan.name}-seed{plan.seed}"
    out_dir = Path(out) if out is not None else default
    if frames_every is None:
        frames_every = plan.frames_every
    frames_every = frames_every if save_frames else 0
    central = CentralFusion()
    recorder = RunDirectory(out_dir, central, frames_every=frames_every, plots=plan.plots)
    runner = Runner(plan, [central, recorder], keep_images=bool(frames_every) or plan.plots,
                    progress=progress)
    try:
        runner.run()
    finally:
        runner.close()
    return json.loads((out_dir / "summary.json").read_text()), out_dir
