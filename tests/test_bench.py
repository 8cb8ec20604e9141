"""`rover-dyn bench all --quick` runs (in under 2 minutes) and writes well-formed outputs:
one greppable line per case, JSON with the environment header, a CSV per suite, a markdown
report, the plots. Nothing here asserts that the machine is fast."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import time

import pytest

from rover_dyn import bench
from rover_dyn.cli import main

LINE = re.compile(r"^BENCH (wheel|rollout|accuracy|scaling) (\S+=\S+ ?)+$")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = main(["bench", "all", "--quick", "--out", str(out)])
    wall = time.perf_counter() - t0
    return rc, out, buf.getvalue(), wall


def test_quick_run_exits_cleanly_in_time(quick_run):
    rc, _, _, wall = quick_run
    assert rc == 0
    assert wall < 120.0, f"bench all --quick took {wall:.0f} s (limit 120 s)"


def test_one_greppable_line_per_case(quick_run):
    _, out, stdout, _ = quick_run
    lines = [ln for ln in stdout.splitlines() if ln.startswith("BENCH ") and not ln.startswith("BENCH target")]
    for ln in lines:
        assert LINE.match(ln), ln
    results = json.loads((out / "results.json").read_text())
    n_cases = sum(len(results[s]["cases"]) for s in bench.SUITES)
    assert len(lines) == n_cases
    wheel = [ln for ln in lines if ln.startswith("BENCH wheel ")]
    for batch in (1, 4, 64, 4096):
        for impl in ("numba", "numpy"):
            assert any(f"batch={batch} impl={impl} " in ln and "evals_per_s=" in ln and " err=" in ln for ln in wheel)
    assert any("model=rover4 solver=aba" in ln and "rtf=" in ln for ln in lines)
    assert any("model=rocker_bogie6 solver=dense" in ln for ln in lines)
    targets = [ln for ln in stdout.splitlines() if ln.startswith("BENCH target ")]
    assert len(targets) == len(results["targets"]) >= 9


def test_json_is_complete(quick_run):
    _, out, _, _ = quick_run

    def no_nan(name):
        raise AssertionError(f"results.json holds {name}: not valid JSON")

    r = json.loads((out / "results.json").read_text(), parse_constant=no_nan)
    env = r["environment"]
    assert env["cpu"] and env["date"] and set(env["versions"]) >= {"numpy", "numba", "pinocchio", "python", "rover_dyn"}
    assert "pinned" in r["affinity"]
    assert r["quick"] is True and r["suites"] == list(bench.SUITES)
    wheel = r["wheel"]["cases"]
    assert {(c["keys"]["batch"], c["keys"]["impl"]) for c in wheel} >= {(b, i) for b in (1, 4, 64, 4096)
                                                                         for i in ("numba", "numpy")}
    for c in wheel:
        m = c["metrics"]
        assert m["evals_per_s"] > 0 and m["us_per_call"] > 0 and 0 <= m["err"] < 1.0
        assert len(c["extra"]["timing"]["samples_s"]) >= 3
    speed = r["rollout"]["speed"]["cases"]
    assert {(c["keys"]["model"], c["keys"]["solver"]) for c in speed} == {
        (m, s) for m in ("rover4", "rocker_bogie6") for s in ("aba", "dense")}
    for c in speed:
        assert c["metrics"]["steps_per_s"] > 0
        assert set(c["extra"]["stage_us"]) >= {"kinematics", "contact_law", "aba", "integration"}
    acc = r["rollout"]["accuracy"]["cases"]
    integrators = {c["keys"]["integrator"] for c in acc if c["keys"]["kind"] == "bench_dt"}
    assert integrators == {"semi_implicit", "symplectic", "rk4", "implicit"}
    for c in acc:
        assert c["metrics"]["diverged"] or c["metrics"]["end_pose_err_m"] >= 0
    assert any(c["keys"]["kind"] == "large_step" for c in acc)
    scal = r["scaling"]
    assert sorted({c["keys"]["wheels"] for c in scal["cases"]}) == [4, 6, 8, 16, 32]
    for key in ("exponent_step_aba", "exponent_step_dense", "exponent_fd_aba", "exponent_fd_dense", "speedup_at_max"):
        assert math.isfinite(scal["summary"][key])


def test_csv_per_suite(quick_run):
    _, out, _, _ = quick_run
    r = json.loads((out / "results.json").read_text())
    cases = [c for s in bench.SUITES for c in r[s]["cases"]]
    for tag in ("wheel", "rollout", "accuracy", "scaling"):
        with open(out / f"{tag}.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == sum(c["suite"] == tag for c in cases) > 0
        assert {row["suite"] for row in rows} == {tag}
    with open(out / "wheel.csv", newline="") as fh:
        row = next(csv.DictReader(fh))
    assert float(row["evals_per_s"]) > 0 and row["impl"] in ("numba", "numba_wrench", "numpy")


def test_report_and_plots(quick_run):
    _, out, _, _ = quick_run
    md = (out / "report.md").read_text()
    assert md.startswith("# rover-dyn bench report")
    for needle in ("CPU:", "versions:", "date:", "pinned to one core:", "## Targets", "## wheel", "## rollout",
                   "## scaling", "stages.png", "scaling.png"):
        assert needle in md, needle
    for png in ("stages.png", "scaling.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_unknown_suite_is_rejected_with_the_valid_names():
    with pytest.raises(bench.BenchError, match="wheel, rollout, scaling"):
        bench.run_suites(["wheels"], quick=True, verbose=False)
    with pytest.raises(SystemExit):
        main(["bench", "nonsense"])


def test_helpers():
    assert bench.fit_exponent([1, 2, 4, 8], [3, 6, 12, 24]) == pytest.approx(1.0)
    assert bench.fit_exponent([1, 2, 4], [1, 8, 64]) == pytest.approx(3.0)
    t = bench.measure(lambda: sum(range(10)), min_time=0.002, repeats=3)
    assert t["min_s"] <= t["median_s"] <= t["max_s"] and len(t["samples_s"]) == 3
    case = {"suite": "wheel", "keys": {"batch": 4, "impl": "numba"}, "metrics": {"evals_per_s": 1.5e6, "err": 1e-5}}
    assert bench.bench_line(case) == "BENCH wheel batch=4 impl=numba evals_per_s=1.500e+06 err=1.000e-05"
    with bench.one_core() as info:
        assert "pinned" in info


def test_generated_trains_load_with_growing_depth(tmp_path):
    """The scaling chassis: W wheels found by the naming convention, nv = 6 + 2W + (W - 4),
    tree depth growing by 2 per trailer, rover4's mass per wheel."""
    scaling = bench.load_benchmark("bench_scaling")
    from rover_dyn.vehicle import load_vehicle

    paths = scaling.write_trains(tmp_path, (4, 6, 16))
    depths = []
    for w, path in paths.items():
        v = load_vehicle(path)
        assert len(v.wheels) == w and len(v.steer_joints) == w
        assert v.model.nv == 6 + 2 * w + (w - 4)
        assert v.mass / w == pytest.approx(35.0 / 4, rel=1e-6)
        depths.append(scaling.tree_depth(v.model))
    assert depths == [2, 4, 14]
    with pytest.raises(ValueError, match="even number"):
        scaling.train_urdf(5)


def test_blas_threads_restored():
    with bench.blas_single_thread() as before:
        pass
    with bench.blas_single_thread() as again:
        assert again == before  # the previous thread counts were put back
