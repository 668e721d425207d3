"""The calibrated area model is honest in a run, not only on its calibration views (issue 12).

A short paper_field run (the UGV circles the cylinder from its first frame, its 6 mm camera at
1.25 m; the UAV's 12 mm camera sees the objects from about 45 deg): the fused observations'
standardised residuals against the analytic truth at their directions (``true_area_m2`` in
``observations.csv``) must have a standard deviation of the order of 1 per kind and camera.
Consecutive frames are correlated and a few seconds cover few views, so the bounds are wide;
the calibration before issue 12's second pass gave 0.05 for the UGV's cylinder (the lid its
calibration counted), which this catches.
"""

import csv
import math
from collections import defaultdict

import numpy as np
import pytest

from sim.cli import main


def zscores_by_kind_and_vehicle(obs_csv) -> dict[tuple[str, str], np.ndarray]:
    """(kind, vehicle) -> z of the fused observations of a run's ``observations.csv``."""
    out = defaultdict(list)
    with open(obs_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            if row["fused"] != "1":
                continue
            z = (float(row["area_m2"]) - float(row["true_area_m2"])) / math.sqrt(
                float(row["variance_m4"]))
            out[(row["kind"], row["vehicle"])].append(z)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.slow
def test_short_paper_field_run_has_standard_zscores(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--no-frames", "--no-progress",
                 "--duration", "12"]) == 0
    z = zscores_by_kind_and_vehicle(out / "observations.csv")
    cyl = z[("cylinder", "ugv1")]
    assert cyl.size >= 40
    report = {k: (v.size, round(float(v.std(ddof=1)), 2), round(float(v.mean()), 2))
              for k, v in z.items() if v.size > 1}
    print(report)
    for (_kind, _veh), v in z.items():
        if v.size < 20:
            continue
        assert 0.4 <= float(v.std(ddof=1)) <= 2.0, report
        assert abs(float(v.mean())) <= 1.5, report
