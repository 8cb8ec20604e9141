"""The workflow on the real single-wheel data of ../shared/data (skipped when absent).

These are not pass/fail checks of physics (nobody knows the true missing effect): they
check that every demo run completes on real data, keeps the JSON contract, and that
anything it names really lowered the out-of-fold error (the gates); the findings are
reported by ``examples/diagnose_real_data.py``.
"""
from __future__ import annotations

import json

import pytest

from rover_dyn.discrepancy import DEMO_RUNS, demo, shared_data_dir

DATA = shared_data_dir()
pytestmark = pytest.mark.skipif(not (DATA / "cmu_3dterra_smooth.csv").exists(),
                                reason=f"shared data folder not found at {DATA} (set ROVER_DYN_SHARED_DATA)")

FAST = [r for r in DEMO_RUNS if r[0] in ("cmu_smooth_driving_beta_le_45", "roverdevkit_ding2011")]


def _check(summary, out):
    for name, s in summary.items():
        assert "skipped" not in s, s
        rep = json.loads((out / name / "report.json").read_text())
        assert rep["added_effects"] == s["added_effects"]
        assert set(rep["heldout_rmse_before"]) == set(rep["channels"])
        assert rep["candidates"] and all(d["why"] for d in rep["candidates"])
        if rep["added_effects"]:
            assert rep["out_of_fold_error_after"] < rep["out_of_fold_error_before"]
        else:
            assert rep["heldout_rmse_after"] == rep["heldout_rmse_before"]
        assert (out / name / "residuals.png").exists()


def test_demo_subset_on_real_data(tmp_path):
    summary = demo(tmp_path, runs=FAST)
    _check(summary, tmp_path)
    assert (tmp_path / "summary.md").exists()


@pytest.mark.slow
def test_demo_all_real_data(tmp_path):
    summary = demo(tmp_path)
    _check(summary, tmp_path)
    print(json.dumps({k: (v["added_effects"], v["conclusion"]) for k, v in summary.items()}, indent=1))
