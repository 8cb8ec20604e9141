"""The discrepancy workflow: find where model and measurement disagree, name the missing
effect from the library (:data:`rover_dyn.terramechanics.EFFECTS`), add it and show the
gap shrink on held-out data.

Stages (one module each):

* :mod:`.data` – measurements -> inputs, channels, soil/wheel groups, noise per channel,
  grouped held-out split and folds;
* :mod:`.parameters` – nuisance soil parameters and each effect's parameters in the
  optimiser's coordinates (null value 0 = the effect absent);
* :mod:`.calibrate` – predictions at the quasi-static sinkage and bounded least squares;
* :mod:`.diagnostics` – residuals in plain words;
* :mod:`.candidates` – screening: projected signatures, identifiability, score test,
  look-alike matrix;
* :mod:`.select` – grouped cross-validation, the gates, forward selection with a
  backward check;
* :mod:`.workflow` – the whole single-wheel workflow; :mod:`.report` – JSON, markdown, PNG;
* :mod:`.trajectory` – the same at the rover level on trajectory logs (multiple shooting);
* :mod:`.synthetic` – planted-effect data for tests and demos.

CLI: ``rover-dyn diagnose DATA.csv --soil jfr2007 --wheel-radius-m 0.09 --wheel-width-m 0.11
--baseline-effects rear_contact,stress_peak_shift --out DIR --json`` and
``rover-dyn diagnose-trajectory``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ..fileio import write_text_atomic
from .select import Config  # noqa: F401
from .workflow import diagnose, diagnose_csv  # noqa: F401

__all__ = ["Config", "diagnose", "diagnose_csv", "demo", "register_cli"]


def _csv_list(text):
    return [t.strip() for t in text.split(",") if t.strip()] if text else None


def run_diagnose(args) -> int:
    from .report import write_reports
    cfg = dict(holdout_fraction=args.holdout_fraction, n_folds=args.folds, seed=args.seed,
               max_effects=args.max_effects, sinkage_offset=args.sinkage_datum_offset)
    cands = _csv_list(args.candidates)
    if cands is not None:
        from ..terramechanics.effects import parse_effects
        cfg["candidates"] = tuple(sorted(parse_effects(cands)))
    result, internals = diagnose_csv(args.data, soil=args.soil, wheel_radius=args.wheel_radius_m,
                                     wheel_width=args.wheel_width_m, baseline_effects=args.baseline_effects,
                                     slip_definition=args.slip_definition, where=args.where,
                                     channels=_csv_list(args.channels), **cfg)
    if args.out:
        write_reports(result, internals, args.out)
        result["report_dir"] = str(args.out)
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        print(summary_text(result))
    return 0


def summary_text(result: dict) -> str:
    lines = [f"{Path(result['data']).name}: {result['conclusion']}"]
    for c in result["channels"]:
        b, a = result["heldout_rmse_before"][c], result["heldout_rmse_after"][c]
        lines.append(f"  {c:10s} held-out RMSE {b:.4g} -> {a:.4g} (noise {result['noise_estimate'][c]:.3g})")
    for d in result["candidates"]:
        lines.append(f"  candidate {d['name']:18s} {d['outcome']:16s} {d['why']}")
    return "\n".join(lines)


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("diagnose", help="name the effects missing from a wheel model, from single-wheel data",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("data", help="single-wheel CSV (columns: slip, slip_angle_deg, load_N, Fx_N, Fy_N, ...)")
    p.add_argument("--soil", help="soil preset (default: the per-row 'soil_simulant' column)")
    p.add_argument("--wheel-radius-m", type=float, help="wheel radius [m] (default: the 'wheel_radius_m' column)")
    p.add_argument("--wheel-width-m", type=float, help="wheel width [m] (default: the 'wheel_width_m' column)")
    p.add_argument("--baseline-effects", default="", help="comma-separated effects on in the baseline model")
    p.add_argument("--candidates", help="restrict the candidates (default: every library effect not in the baseline)")
    p.add_argument("--slip-definition", default="heading", choices=("heading", "total-travel"),
                   help="heading: eq. (3); total-travel: s relative to the total travel speed (CMU test bed)")
    p.add_argument("--where", action="append", metavar="CONDITION",
                   help="select rows, e.g. wheel_type=lugged or slip_angle_deg<=45 (repeatable)")
    p.add_argument("--channels", help="restrict the channels (e.g. Fx_N,Fy_N)")
    p.add_argument("--holdout-fraction", type=float, default=0.25)
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-effects", type=int, default=3)
    p.add_argument("--sinkage-datum-offset", action="store_true",
                   help="fit an additive datum offset of the measured sinkage (nuisance)")
    p.add_argument("--out", help="report directory (written atomically)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run_diagnose)
    try:
        from .trajectory import register_cli as reg_traj
    except ImportError:  # rollout not available yet
        return
    reg_traj(subparsers)


def shared_data_dir() -> Path:
    """../shared/data relative to the repository (or $ROVER_DYN_SHARED_DATA)."""
    env = os.environ.get("ROVER_DYN_SHARED_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


#: The real-data runs of the demo: (name, file, keyword arguments of diagnose_csv).
DEMO_RUNS = (
    ("cmu_smooth", "cmu_3dterra_smooth.csv",
     dict(soil="cmu-sand", wheel_radius=0.058, wheel_width=0.050, slip_definition="total-travel",
          baseline_effects="rear_contact,stress_peak_shift", sinkage_offset=True)),
    # the domain the seed's model was written for: driving, moderate slip angles
    ("cmu_smooth_driving_beta_le_45", "cmu_3dterra_smooth.csv",
     dict(soil="cmu-sand", wheel_radius=0.058, wheel_width=0.050, slip_definition="total-travel",
          where=["slip>=-0.05", "slip_angle_deg<=45"],
          baseline_effects="rear_contact,stress_peak_shift", sinkage_offset=True)),
    # one source = one soil, smooth and lugged wheel together: the contrast that can
    # separate the grouser effect from the soil's shear modulus
    ("roverdevkit_ding2011", "roverdevkit_single_wheel.csv",
     dict(where={"source": "ding2011"}, baseline_effects="rear_contact,stress_peak_shift")),
    ("roverdevkit_wang_han_2016", "roverdevkit_single_wheel.csv",
     dict(where={"source": "wang_han_2016_kls1"}, baseline_effects="rear_contact,stress_peak_shift")),
    ("roverdevkit_smooth", "roverdevkit_single_wheel.csv",
     dict(where={"wheel_type": "smooth"}, baseline_effects="rear_contact,stress_peak_shift")),
    ("roverdevkit_lugged", "roverdevkit_single_wheel.csv",
     dict(where={"wheel_type": "lugged"}, baseline_effects="rear_contact,stress_peak_shift")),
)


def demo(out_dir, data_dir=None, runs=None) -> dict:
    """Run the workflow on the real data files and write one report folder per run plus
    ``summary.json`` / ``summary.md`` into ``out_dir``. Returns the summary."""
    from .report import write_reports
    data_dir = Path(data_dir) if data_dir else shared_data_dir()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for name, fname, kw in runs or DEMO_RUNS:
        path = data_dir / fname
        if not path.exists():
            summary[name] = {"skipped": f"{path} not found"}
            continue
        result, internals = diagnose_csv(path, **kw)
        write_reports(result, internals, out / name)
        summary[name] = {k: result[k] for k in ("data", "n_rows", "channels", "added_effects", "conclusion",
                                               "heldout_rmse_before", "heldout_rmse_after", "noise_estimate",
                                               "explained_fraction", "flags", "ties")}
        summary[name]["candidates"] = [{k: d[k] for k in ("name", "outcome", "why")} for d in result["candidates"]]
        summary[name]["calibrated_soil"] = result["final_fit"]["soil_first_group"]
        summary[name]["parameters_at_bounds"] = result["final_fit"]["parameters_at_bounds"]
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    lines = ["# Discrepancy workflow on the real data\n"]
    for name, s in summary.items():
        if "skipped" in s:
            lines.append(f"## {name}\nskipped: {s['skipped']}\n")
            continue
        lines.append(f"## {name}\n\n{s['conclusion']}.\n")
        lines.append("| channel | held-out RMSE before | after | noise |\n|---|---|---|---|")
        for c in s["channels"]:
            lines.append(f"| {c} | {s['heldout_rmse_before'][c]:.4g} | {s['heldout_rmse_after'][c]:.4g} | {s['noise_estimate'][c]:.3g} |")
        lines.append("\nCalibrated soil (final model): " + ", ".join(f"{k} = {v:.4g}" for k, v in s["calibrated_soil"].items())
                     + (f"; at bounds: {', '.join(s['parameters_at_bounds'])}" if s["parameters_at_bounds"] else "") + "\n")
        lines += [f"- {d['name']}: {d['outcome']} – {d['why']}" for d in s["candidates"]]
        lines.append(f"\nFull report: [{name}/report.md]({name}/report.md)\n")
    write_text_atomic(out / "summary.md", "\n".join(lines))
    return summary


def main(argv=None) -> int:  # pragma: no cover - convenience
    parser = argparse.ArgumentParser(prog="python -m rover_dyn.discrepancy")
    register_cli(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
