"""``rover-dyn bench``: speed, accuracy and scaling, each against a baseline measured in the
same run, written as greppable lines, JSON, CSV, a markdown report and plots.

Suites (the measurements live in ``benchmarks/``, one file each; this module runs them,
checks the targets and writes the outputs):

* ``wheel`` (``benchmarks/bench_wheel.py``): contact-law evaluations/s for batches of 1, 4,
  64, 4096 wheels, numba kernel against the plain NumPy implementation of the same
  equations, each with its force error against a converged (2000-node) reference.
* ``rollout`` (``benchmarks/bench_rollout.py``, the dynamics developer's, called as-is; and
  ``benchmarks/bench_accuracy.py``): steps/s, real-time factor and the time split by stage
  at dt = 1 ms for rover4 and rocker_bogie6, ABA against the dense CRBA + Cholesky solve;
  end-pose error of every integrator at dt = 1 ms and of the large-step integrator, against
  a 0.1 ms reference, with the real-time factor of each.
* ``scaling`` (``benchmarks/bench_scaling.py``): cost per step against the number of wheels
  (4 ... 32) on generated chassis whose tree depth grows, with fitted growth exponents.

Method: warm-up first (numba compiled, the rover moving), then repeats; the median is
reported with its spread (min-max) and the fastest repeat. The process is pinned to one
core (``os.sched_setaffinity``, the idlest one) and OpenBLAS limited to one thread for the
run; the report says so.

Outputs in ``--out DIR``: ``results.json`` (everything, with the environment header),
``wheel.csv``, ``rollout.csv``, ``accuracy.csv``, ``scaling.csv`` (one row per case),
``report.md``, ``scaling.png``, ``stages.png``, ``generated_urdf/`` (the scaling chassis).
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import importlib.util
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from .errors import RoverDynError
from .fileio import write_text_atomic

SUITES = ("wheel", "rollout", "scaling")
REPO = Path(__file__).resolve().parents[1]
BENCH_DIR = REPO / "benchmarks"

#: The issue's targets (one core): (suite, name, comparison, value, unit, description).
TARGETS = {
    "wheel_evals_per_s": (">=", 1.0e6, "evals/s", "contact law, batch >= 64 (numba)"),
    "wheel_us_per_4": ("<=", 10.0, "us", "one 4-wheel call (numba)"),
    "wheel_err": ("<=", 1.0e-3, "-", "contact-law force error vs 2000-node reference"),
    "rollout_steps_per_s": (">=", 2.0e4, "steps/s", "rover4, ABA, dt = 1 ms"),
    "rollout_rtf": (">=", 20.0, "x", "rover4 real-time factor at dt = 1 ms"),
    "aba_speedup_min": (">=", 1.0, "x", "ABA ahead of dense at every size (whole step)"),
    "aba_speedup_32": (">=", 3.0, "x", "ABA vs dense at 32 wheels (whole step)"),
    "aba_exponent": ("<=", 1.1, "-", "fitted growth exponent of the ABA step cost in wheels"),
    "large_step_rtf": (">=", 500.0, "x", "large-step integrator on the 13 s manoeuvre, end-pose error <= 1 cm"),
}


class BenchError(RoverDynError):
    """A benchmark cannot run (missing benchmarks/ directory, bad option)."""


# --------------------------------------------------------------------------------------
# Measurement helpers (used by the benchmarks/ modules)
# --------------------------------------------------------------------------------------

def measure(fn, min_time: float = 0.1, repeats: int = 5, warmup: int = 3) -> dict:
    """Time ``fn()``: ``warmup`` calls, then ``repeats`` timed runs of n calls each, n chosen
    so that one run lasts about ``min_time`` [s]. Returns per-call seconds: median, min, max
    and every sample of the wall time, and the median of the process CPU time
    (``cpu_median_s``: the time this process ran, whatever else competed for the core)."""
    for _ in range(warmup):
        fn()
    pc, cpu = time.perf_counter, time.process_time
    n = 1
    while True:
        t0 = pc()
        for _ in range(n):
            fn()
        elapsed = pc() - t0
        if elapsed >= 0.2 * min_time or n >= 1 << 22:
            break
        n *= 4
    n = max(1, int(round(n * min_time / max(elapsed, 1e-9))))
    samples, cpu_samples = [], []
    for _ in range(repeats):
        t0, c0 = pc(), cpu()
        for _ in range(n):
            fn()
        samples.append((pc() - t0) / n)
        cpu_samples.append((cpu() - c0) / n)
    return {"median_s": statistics.median(samples), "min_s": min(samples), "max_s": max(samples),
            "samples_s": samples, "cpu_median_s": statistics.median(cpu_samples), "cpu_samples_s": cpu_samples,
            "calls_per_repeat": n}


def time_steps_interleaved(models, steps: int, rounds: int, dt: float = 1e-3, solvers=("aba", "dense"),
                           split_steps: int = 1000) -> list[dict]:
    """Whole-step timings of every (model, solver) with bench_rollout's own functions
    (``_system``: build + 1 s warm-up; ``time_rollout``; ``stage_split``), measured in
    ``rounds`` interleaved rounds (one run of ``steps`` steps of each case per round), so that
    a change in the machine's load hits every case alike; median, fastest round and median
    CPU time per step. Returns run_benchmark-shaped dicts."""
    br = load_benchmark("bench_rollout")
    systems = []
    for urdf in models:
        for solver in solvers:
            system, q, v = br._system(str(urdf), dense=(solver == "dense"))
            systems.append((Path(urdf).stem, solver, system, q, v))
    rates = {i: [] for i in range(len(systems))}
    cpu_rates = {i: [] for i in range(len(systems))}
    for _ in range(rounds):
        for i, (_, _, system, q, v) in enumerate(systems):
            t = br.time_rollout(system, q, v, dt, steps, 1)
            rates[i].append(t["steps_per_s"])
            if "cpu_steps_per_s" in t:
                cpu_rates[i].append(t["cpu_steps_per_s"])
    out = []
    for i, (name, solver, system, q, v) in enumerate(systems):
        med = statistics.median(rates[i])
        case = {"model": name, "solver": solver, "wheels": system.W, "nv": system.nv, "steps_per_s": med,
                "rtf": med * dt, "us_per_step": 1e6 / med, "spread_steps_per_s": [min(rates[i]), max(rates[i])],
                "stage_us": br.stage_split(system, q, v, dt, min(steps, split_steps))}
        if cpu_rates[i]:
            case["cpu_us_per_step"] = 1e6 / statistics.median(cpu_rates[i])
        out.append(case)
    return out


def spread_percent(samples) -> float:
    """(max - min) / median of timing samples, in percent."""
    med = statistics.median(samples)
    return 100.0 * (max(samples) - min(samples)) / med if med > 0 else float("nan")


def fit_exponent(x, y) -> float:
    """Slope of log(y) against log(x) by least squares: y ~ x^p."""
    import numpy as np

    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def _cpu_idle_fractions(interval: float = 0.2) -> dict:
    def read():
        out = {}
        with open("/proc/stat") as fh:
            for line in fh:
                if line.startswith("cpu") and line[3].isdigit():
                    f = line.split()
                    vals = [int(v) for v in f[1:]]
                    out[int(f[0][3:])] = (vals[3] + (vals[4] if len(vals) > 4 else 0), sum(vals))
        return out
    a = read()
    time.sleep(interval)
    b = read()
    return {c: (b[c][0] - a[c][0]) / max(b[c][1] - a[c][1], 1) for c in a if c in b}


@contextmanager
def one_core():
    """Pin this process to one core (the idlest allowed one) for the block; yields a dict
    saying what was done. Restores the previous affinity afterwards."""
    info = {"pinned": False}
    if not hasattr(os, "sched_setaffinity"):
        info["reason"] = "os.sched_setaffinity not available on this platform"
        yield info
        return
    before = os.sched_getaffinity(0)
    try:
        idle = _cpu_idle_fractions()
    except OSError:
        idle = {}
    allowed = sorted(before)
    cpu = max(allowed, key=lambda c: idle.get(c, 0.0))
    try:
        os.sched_setaffinity(0, {cpu})
        info.update(pinned=True, cpu=cpu, allowed_before=allowed,
                    idle_fraction_before={str(c): round(idle.get(c, float("nan")), 3) for c in allowed})
    except OSError as exc:
        info["reason"] = f"sched_setaffinity failed: {exc}"
    try:
        yield info
    finally:
        if info["pinned"]:
            os.sched_setaffinity(0, before)


_BLAS_GET = ("openblas_get_num_threads", "scipy_openblas_get_num_threads", "scipy_openblas_get_num_threads64_",
             "openblas_get_num_threads64_")
_BLAS_SET = ("openblas_set_num_threads", "scipy_openblas_set_num_threads", "scipy_openblas_set_num_threads64_",
             "openblas_set_num_threads64_")


@contextmanager
def blas_single_thread():
    """Limit every loaded OpenBLAS (NumPy's and SciPy's, which numba's ``np.linalg`` uses) to
    one thread for the block, as threadpoolctl would; yields {library: threads before}.
    On one core, extra BLAS threads only compete (numba's inverse of a 98 x 98 matrix takes
    ~30 ms with 2 threads on a busy 2-core machine, ~0.5 ms with 1)."""
    import ctypes

    import numpy  # noqa: F401 - load the libraries before looking for them
    import scipy.linalg  # noqa: F401
    import scipy.linalg.cython_lapack  # noqa: F401

    libs = {}
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.rsplit("/", 1)[-1].lower() and ".so" in ln})
    except OSError:
        paths = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        get = next((getattr(lib, n) for n in _BLAS_GET if hasattr(lib, n)), None)
        put = next((getattr(lib, n) for n in _BLAS_SET if hasattr(lib, n)), None)
        if get is None or put is None:
            continue
        get.restype = ctypes.c_int
        before = int(get())
        put(ctypes.c_int(1))
        libs[Path(path).name] = (before, put)
    try:
        yield {name: before for name, (before, _) in libs.items()}
    finally:
        for before, put in libs.values():
            put(ctypes.c_int(before))


def environment() -> dict:
    """Versions, CPU, date, load: the header of every output."""
    import numba
    import numpy as np
    import pinocchio as pin
    import scipy

    from . import __version__

    cpu = platform.processor() or platform.machine()
    flags = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name") and cpu == (platform.processor() or platform.machine()):
                    cpu = line.split(":", 1)[1].strip()
                elif line.startswith("cpu MHz") and "mhz" not in flags:
                    flags = f"mhz={line.split(':', 1)[1].strip()}"
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=5).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", False
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "cpu": cpu, "cpu_info": flags, "logical_cpus": os.cpu_count(),
        "load_average_1_5_15": [round(x, 2) for x in load],
        "platform": platform.platform(),
        "versions": {"rover_dyn": __version__, "python": sys.version.split()[0], "numpy": np.__version__,
                     "scipy": scipy.__version__, "numba": numba.__version__, "pinocchio": pin.__version__},
        "git_commit": commit + ("+dirty" if dirty else ""),
    }


def load_benchmark(name: str):
    """Import ``benchmarks/<name>.py`` (the benchmarks sit beside the package, not in it)."""
    path = BENCH_DIR / f"{name}.py"
    if not path.is_file():
        raise BenchError(f"{path} not found: `rover-dyn bench` needs the source checkout "
                         f"(pip install -e .) with its benchmarks/ directory")
    key = f"_rover_dyn_benchmarks_{name}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------
# Cases and the greppable line
# --------------------------------------------------------------------------------------

def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        a = abs(v)
        if a != 0 and (a >= 1e6 or a < 1e-2):
            return f"{v:.3e}"
        return f"{v:.4g}" if a < 100 else f"{v:.0f}"
    return str(v).replace(" ", "_")


def bench_line(case: dict) -> str:
    """``BENCH <suite> key=value ... metric=value ...`` (one line per case, no spaces in values)."""
    parts = [f"BENCH {case['suite']}"]
    parts += [f"{k}={_fmt(v)}" for k, v in case["keys"].items()]
    parts += [f"{k}={_fmt(v)}" for k, v in case["metrics"].items()]
    return " ".join(parts)


def emit(case: dict, verbose: bool = True) -> dict:
    if verbose:
        print(bench_line(case), flush=True)
    return case


# --------------------------------------------------------------------------------------
# Suites
# --------------------------------------------------------------------------------------

def run_wheel(quick: bool, verbose: bool = True) -> dict:
    return load_benchmark("bench_wheel").run(quick=quick, emit=lambda c: emit(c, verbose))


def run_rollout(quick: bool, verbose: bool = True) -> dict:
    """bench_rollout (as its owner wrote it) for speed and the stage split, then the accuracy
    benchmark (integrators against a fine-dt reference, the large-step integrator)."""
    steps, repeats = (300, 3) if quick else (1000, 11)  # many short rounds: some run uncontended
    raw = time_steps_interleaved([REPO / "urdf" / "rover4.urdf", REPO / "urdf" / "rocker_bogie6.urdf"], steps, repeats)
    dt = 1e-3
    cases = []
    for c in raw:
        split = c.get("stage_us", {})
        metrics = {"steps_per_s": c["steps_per_s"], "rtf": c["rtf"], "us_per_step": c["us_per_step"],
                   "us_per_step_best": 1e6 / c["spread_steps_per_s"][1],
                   "spread_pct": 100.0 * (c["spread_steps_per_s"][1] - c["spread_steps_per_s"][0]) / c["steps_per_s"]}
        if "cpu_us_per_step" in c:
            metrics["cpu_us_per_step"] = c["cpu_us_per_step"]
        metrics.update({f"{k}_us": v for k, v in split.items()})
        cases.append(emit({"suite": "rollout", "keys": {"model": c["model"], "solver": c["solver"], "wheels": c["wheels"],
                                                          "nv": c["nv"], "dt": dt},
                           "metrics": metrics,
                           "extra": {"spread_steps_per_s": c["spread_steps_per_s"], "stage_us": split}}, verbose))
    by = {(c["keys"]["model"], c["keys"]["solver"]): c for c in cases}
    for model in {c["keys"]["model"] for c in cases}:
        if (model, "aba") in by and (model, "dense") in by:
            by[(model, "aba")]["metrics"]["speedup_vs_dense"] = (
                by[(model, "dense")]["metrics"]["us_per_step"] / by[(model, "aba")]["metrics"]["us_per_step"])
    acc = load_benchmark("bench_accuracy").run(quick=quick, emit=lambda c: emit(c, verbose))
    return {"speed": {"steps": steps, "repeats": repeats, "dt": dt, "cases": cases,
                      "method": (f"benchmarks/bench_rollout.py (_system: 1 s warm-up; time_rollout; stage_split), "
                                 f"{repeats} interleaved rounds of {steps} steps per case: median, fastest round "
                                 f"(us_per_step_best), median process CPU time (cpu_us_per_step).")},
            "accuracy": acc, "cases": cases + acc["cases"]}


def run_scaling(quick: bool, verbose: bool = True, workdir: Path | None = None) -> dict:
    return load_benchmark("bench_scaling").run(quick=quick, emit=lambda c: emit(c, verbose), workdir=workdir)


RUNNERS = {"wheel": run_wheel, "rollout": run_rollout, "scaling": run_scaling}


# --------------------------------------------------------------------------------------
# Targets
# --------------------------------------------------------------------------------------

def _verdict(key, measured, best=None, cpu=None):
    """Verdict on the median (``measured``); ``best``: the same figure from the fastest repeat,
    ``cpu``: from the median process CPU time (both: what the code does when no other process
    competes for the core), shown beside it."""
    op, value, unit, desc = TARGETS[key]
    if measured is None or (isinstance(measured, float) and not math.isfinite(measured)):
        met = None
    else:
        met = measured >= value if op == ">=" else measured <= value
    met_best = None if best is None else (best >= value if op == ">=" else best <= value)
    return {"target": key, "description": desc, "op": op, "value": value, "unit": unit,
            "measured": measured, "met": met, "best_repeat": best, "met_best_repeat": met_best,
            "cpu_time": cpu, "met_cpu_time": None if cpu is None else (cpu >= value if op == ">=" else cpu <= value)}


def check_targets(results: dict) -> list[dict]:
    """One verdict per target whose suite ran."""
    out = []
    w = results.get("wheel")
    if w:
        numba_cases = [c for c in w["cases"] if c["keys"]["impl"] == "numba"]
        big = [c["metrics"] for c in numba_cases if c["keys"]["batch"] >= 64]
        four = [c["metrics"] for c in numba_cases if c["keys"]["batch"] == 4]
        errs = [c["metrics"]["err"] for c in numba_cases]
        out.append(_verdict("wheel_evals_per_s", min(m["evals_per_s"] for m in big) if big else None,
                            min(m["evals_per_s_best"] for m in big) if big else None,
                            min(m["evals_per_s_cpu"] for m in big) if big else None))
        out.append(_verdict("wheel_us_per_4", four[0]["us_per_call"] if four else None,
                            four[0]["us_per_call_best"] if four else None, four[0]["cpu_us_per_call"] if four else None))
        out.append(_verdict("wheel_err", max(errs) if errs else None))
    r = results.get("rollout")
    if r:
        rv = [c for c in r["speed"]["cases"] if c["keys"]["model"] == "rover4" and c["keys"]["solver"] == "aba"]
        if rv:
            best = rv[0]["extra"]["spread_steps_per_s"][1]
            cpu_us = rv[0]["metrics"].get("cpu_us_per_step")
            cpu = 1e6 / cpu_us if cpu_us else None
            out.append(_verdict("rollout_steps_per_s", rv[0]["metrics"]["steps_per_s"], best, cpu))
            out.append(_verdict("rollout_rtf", rv[0]["metrics"]["rtf"], best * r["speed"]["dt"],
                                None if cpu is None else cpu * r["speed"]["dt"]))
        out.append(_verdict("large_step_rtf", r["accuracy"].get("large_step_best_rtf"),
                            r["accuracy"].get("large_step_best_rtf_fastest_repeat")))
    s = results.get("scaling")
    if s:
        sp = s["summary"]
        out.append(_verdict("aba_speedup_min", sp.get("speedup_min"), sp.get("speedup_min_best"), sp.get("speedup_min_cpu")))
        out.append(_verdict("aba_speedup_32", sp.get("speedup_at_max"), sp.get("speedup_at_max_best"),
                            sp.get("speedup_at_max_cpu")))
        out.append(_verdict("aba_exponent", sp.get("exponent_step_aba"), sp.get("exponent_step_aba_best"),
                            sp.get("exponent_step_aba_cpu")))
    return out


# --------------------------------------------------------------------------------------
# Writers: JSON, CSV, markdown, plots
# --------------------------------------------------------------------------------------

def _jsonable(x):
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_csv(path: Path, cases: list[dict]) -> None:
    keys, metrics = [], []
    for c in cases:
        keys += [k for k in c["keys"] if k not in keys]
        metrics += [m for m in c["metrics"] if m not in metrics]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["suite", *keys, *metrics])
        for c in cases:
            w.writerow([c["suite"], *(c["keys"].get(k, "") for k in keys),
                        *("" if c["metrics"].get(m) is None else c["metrics"].get(m, "") for m in metrics)])
    tmp.replace(path)


def _md_table(cases: list[dict], metrics: list[str] | None = None) -> str:
    if not cases:
        return "(no cases)\n"
    keys = []
    for c in cases:
        keys += [k for k in c["keys"] if k not in keys]
    if metrics is None:
        metrics = []
        for c in cases:
            metrics += [m for m in c["metrics"] if m not in metrics]
    head = "| " + " | ".join(keys + metrics) + " |\n|" + "---|" * (len(keys) + len(metrics)) + "\n"
    rows = ["| " + " | ".join([_fmt(c["keys"].get(k, "")) for k in keys]
                              + [_fmt(c["metrics"][m]) if c["metrics"].get(m) is not None else "" for m in metrics]) + " |"
            for c in cases]
    return head + "\n".join(rows) + "\n"


def write_report(path: Path, results: dict) -> None:
    env, core = results["environment"], results["affinity"]
    v = env["versions"]
    lines = [f"# rover-dyn bench report ({'quick' if results['quick'] else 'full'})", "",
             f"- date: {env['date']}",
             f"- CPU: {env['cpu']} ({env['logical_cpus']} logical CPUs; {env['cpu_info']})",
             "- pinned to one core: " + (f"yes, CPU {core['cpu']} (idle fractions before: {core['idle_fraction_before']})"
                                          if core.get("pinned") else f"no ({core.get('reason', '')})"),
             f"- load average at start (1/5/15 min): {env['load_average_1_5_15']}"
             " (a shared machine: other processes' load makes every figure pessimistic)",
             "- versions: " + ", ".join(f"{k} {val}" for k, val in v.items()),
             f"- git: {env['git_commit']}; platform: {env['platform']}",
             f"- BLAS threads: {env['blas_threads']}",
             f"- command: `{results['command']}`; wall time {results['wall_s']:.1f} s", "",
             "Timing: warm-up, then repeats; median wall time reported, spread = (max - min) / median; "
             "*_best = fastest repeat, cpu_* = median process CPU time (both less sensitive to other processes).", ""]
    verdicts = results.get("targets", [])
    if verdicts:
        yes = lambda m: "n/a" if m is None else ("yes" if m else "**no**")  # noqa: E731
        num = lambda x: "n/a" if x is None else _fmt(float(x))  # noqa: E731
        lines += ["## Targets", "", "Verdict on the median wall time; the fastest repeat and the median process CPU "
                  "time beside it show what the code does when nothing else competes for the core.", "",
                  "| target | measured (median) | goal | met | fastest repeat | met | CPU time | met |",
                  "|---|---|---|---|---|---|---|---|"]
        for t in verdicts:
            lines.append(f"| {t['description']} | {num(t['measured'])} {t['unit']} | {t['op']} {_fmt(float(t['value']))} "
                         f"| {yes(t['met'])} | {num(t.get('best_repeat'))} | {yes(t.get('met_best_repeat'))} "
                         f"| {num(t.get('cpu_time'))} | {yes(t.get('met_cpu_time'))} |")
        lines.append("")
    if "wheel" in results:
        w = results["wheel"]
        lines += ["## wheel: contact-law evaluations/s and force error", "", w["method"], "",
                  _md_table(w["cases"], ["evals_per_s", "us_per_call", "spread_pct", "evals_per_s_best",
                                         "us_per_call_best", "cpu_us_per_call", "err", "err_median",
                                         "speedup_vs_numpy"])]
    if "rollout" in results:
        r = results["rollout"]
        lines += ["## rollout: steps/s, real-time factor, stage split (dt = 1 ms)", "", r["speed"]["method"], "",
                  _md_table(r["speed"]["cases"]), "", "![stage split](stages.png)", "",
                  "## rollout accuracy: end-pose error against a fine-dt reference", "", r["accuracy"]["method"], "",
                  _md_table(r["accuracy"]["cases"]), ""]
        for note in r["accuracy"].get("notes", []):
            lines.append(f"- {note}")
        lines.append("")
    if "scaling" in results:
        s = results["scaling"]
        lines += ["## scaling: cost per step against the number of wheels", "", s["method"], ""]
        titles = {"step": "Whole step (dt = 1 ms), with its stage split", "fd": "Forward dynamics alone",
                  "refresh": "Semi-implicit operator refresh and its parts (inside the step's integration stage)"}
        for what, title in titles.items():
            sub = [c for c in s["cases"] if c["keys"]["what"] == what]
            if sub:
                lines += [f"### {title}", "", _md_table(sub), ""]
        lines += ["Fitted growth exponents (cost ~ wheels^p) and ABA/dense ratios:", ""]
        for k, val in s["summary"].items():
            lines.append(f"- {k}: {_fmt(val) if isinstance(val, float) else val}")
        lines += ["", "![scaling](scaling.png)", ""]
    write_text_atomic(path, "\n".join(lines) + "\n")


def write_plots(out: Path, results: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    stage_sets = []
    if "rollout" in results:
        stage_sets += [(f"{c['keys']['model']}\n{c['keys']['solver']}", c["extra"]["stage_us"])
                       for c in results["rollout"]["speed"]["cases"]]
    if "scaling" in results:
        stage_sets += [(f"{c['keys']['wheels']}w\n{c['keys']['solver']}", c["extra"]["stage_us"])
                       for c in results["scaling"]["cases"] if c["keys"]["what"] == "step"]
    if stage_sets:
        stages = []
        for _, d in stage_sets:
            stages += [k for k in d if k not in stages]
        fig, ax = plt.subplots(figsize=(max(6.0, 0.7 * len(stage_sets) + 2), 4.5))
        bottom = np.zeros(len(stage_sets))
        x = np.arange(len(stage_sets))
        for st in stages:
            vals = np.array([d.get(st, 0.0) for _, d in stage_sets])
            ax.bar(x, vals, bottom=bottom, label="aba (dense: CRBA + Cholesky)" if st == "aba" else st)
            bottom += vals
        ax.set_xticks(x, [lbl for lbl, _ in stage_sets], fontsize=7)
        ax.set_ylabel("time per step [us]")
        ax.set_yscale("log" if bottom.max() > 30 * max(bottom.min(), 1e-9) else "linear")
        ax.set_title("time per step by stage (dt = 1 ms, semi-implicit Euler)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "stages.png", dpi=110)
        plt.close(fig)
        written.append("stages.png")
    if "scaling" in results:
        s = results["scaling"]
        fig, ax = plt.subplots(figsize=(6.5, 4.8))
        series = {}
        metric = {"step": "us_per_step", "fd": "us_per_call", "refresh": "total_us"}
        style = {"step": "o-", "fd": "s--", "refresh": "^:"}
        for c in s["cases"]:
            what = c["keys"]["what"]
            if metric.get(what) in c["metrics"]:
                series.setdefault((what, c["keys"]["solver"]), []).append((c["keys"]["wheels"], c["metrics"][metric[what]]))
        for (what, solver), pts in sorted(series.items()):
            pts.sort()
            xw, yw = zip(*pts)
            p = fit_exponent(xw, yw) if len(xw) >= 2 else float("nan")
            ax.loglog(xw, yw, style[what], label=f"{what} {solver} (p = {p:.2f})")
        ax.set_xlabel("wheels")
        ax.set_ylabel("time [us]")
        ax.text(0.01, 0.99, "step: whole step at dt = 1 ms; fd: forward dynamics alone;\n"
                "refresh: semi-implicit operator refresh", transform=ax.transAxes, va="top", fontsize=7)
        ax.set_title("cost against the number of wheels (generated trains)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "scaling.png", dpi=110)
        plt.close(fig)
        written.append("scaling.png")
    return written


# --------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------

def run_suites(suites, quick: bool = False, out=None, verbose: bool = True, command: str = "") -> dict:
    """Run the suites pinned to one core; write every output into ``out`` (if given)."""
    unknown = [s for s in suites if s not in SUITES]
    if unknown:
        raise BenchError(f"unknown benchmark(s) {unknown}; valid: {', '.join(SUITES)} or all")
    t0 = time.perf_counter()
    results = {"quick": quick, "suites": list(suites), "command": command or f"rover-dyn bench {' '.join(suites)}"}
    with one_core() as core, blas_single_thread() as blas:
        results["environment"] = environment()
        results["affinity"] = core
        results["environment"]["blas_threads"] = (
            "1 during the run (was: " + ", ".join(f"{k} {v}" for k, v in blas.items()) + ")" if blas
            else "not limited (no OpenBLAS found)")
        if verbose:
            env = results["environment"]
            print(f"# bench: {env['cpu']}, " + (f"pinned to CPU {core['cpu']}" if core["pinned"] else "not pinned")
                  + f", load {env['load_average_1_5_15']}, " + ", ".join(f"{k} {v}" for k, v in env["versions"].items()),
                  flush=True)
        workdir = Path(out) / "generated_urdf" if out is not None else None
        for name in suites:
            if name == "scaling":
                results[name] = RUNNERS[name](quick, verbose, workdir=workdir)
            else:
                results[name] = RUNNERS[name](quick, verbose)
    results["wall_s"] = time.perf_counter() - t0
    results["targets"] = check_targets(results)
    if verbose:
        for t in results["targets"]:
            met = "n/a" if t["met"] is None else ("met" if t["met"] else "MISSED")
            best = t.get("best_repeat")
            print(f"BENCH target name={t['target']} measured={_fmt(t['measured']) if t['measured'] is not None else 'nan'} "
                  f"goal={t['op']}{_fmt(float(t['value']))} verdict={met} "
                  f"best_repeat={_fmt(best) if best is not None else 'nan'} "
                  f"cpu_time={_fmt(t['cpu_time']) if t.get('cpu_time') is not None else 'nan'}", flush=True)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        by_tag: dict = {}  # one CSV per kind of case (the rollout suite also gives accuracy cases)
        for name in suites:
            for c in results[name]["cases"]:
                by_tag.setdefault(c["suite"], []).append(c)
        for tag, cases in by_tag.items():
            write_csv(out / f"{tag}.csv", cases)
        results["csv"] = [f"{tag}.csv" for tag in by_tag]
        results["plots"] = write_plots(out, results)
        write_text_atomic(out / "results.json", json.dumps(_jsonable(results), indent=2))
        write_report(out / "report.md", results)
        if verbose:
            print(f"# bench: wrote {out}/results.json, report.md, " + ", ".join(results["csv"])
                  + (", " + ", ".join(results["plots"]) if results["plots"] else "") + f" in {results['wall_s']:.1f} s",
                  flush=True)
    return results


def register_cli(subparsers) -> None:
    p = subparsers.add_parser(
        "bench", help="benchmarks: speed, accuracy and scaling against baselines in the same run",
        description="Run the benchmarks (wheel: contact law; rollout: steps/s, stage split, integrator accuracy; "
                    "scaling: cost per step against wheels). One 'BENCH ...' line per case on stdout; with --out, "
                    "results.json, one CSV per kind of case, report.md and plots.")
    p.add_argument("suite", nargs="?", default="all", choices=(*SUITES, "all"), help="which benchmark (default: all)")
    p.add_argument("--quick", action="store_true", help="fewer repeats and shorter runs (all: under 2 minutes)")
    p.add_argument("--out", default=None, help="output directory for JSON, CSV, report and plots")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    suites = SUITES if args.suite == "all" else (args.suite,)
    cmd = f"rover-dyn bench {args.suite}" + (" --quick" if args.quick else "") + (f" --out {args.out}" if args.out else "")
    run_suites(suites, quick=args.quick, out=args.out, command=cmd)
    return 0
