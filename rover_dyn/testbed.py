"""The virtual single-wheel test bed (seed, section IV) and the ``rover-dyn wheel`` command.

The rig of the seed drives the wheel at a constant rim speed r omega = 0.036 m/s, sets the
slip ratio by the carriage speed (0 to 0.9 by 0.1) and the slip angle by the steering
part (0 to 16° by 4°) under a load of 64.7 N. The vertical axis is free, so the sinkage is
the quasi-static one: F_z(h; s, beta) = W. In this steady rig the forces do not depend on
the rim speed itself (the law is rate-independent); it is recorded with the results.

Measured overlays: rows are evaluated at their own (slip, slip angle, load). When a file
carries ``rim_speed_m_s`` and ``carriage_speed_m_s`` (the CMU data), the slip ratio is
recomputed from the velocity component *along the heading*, v_x = V cos(beta), as eq. (3)
defines it (the CMU file's own slip uses the total travel speed V); the choice is printed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParameterError
from .fileio import write_text_atomic
from .soil import WheelParameters, soil_preset, wheel_preset
from .terramechanics import ContactModel, parse_effects, quasi_static_sinkage, wheel_forces
from .terramechanics.effects import ALL_EFFECTS

SEED_SLIPS = tuple(round(0.1 * i, 1) for i in range(10))
SEED_SLIP_ANGLES_DEG = (0.0, 4.0, 8.0, 12.0, 16.0)
SEED_LOAD_N = 64.7
SEED_RIM_SPEED = 0.036

OUTPUT_KEYS = ("sinkage_m", "Fx_N", "Fy_N", "Fy_shear_N", "Fy_bulldozing_N", "Fz_N", "T_Nm", "Mx_Nm", "Mz_Nm")


def evaluate(model: ContactModel, slip, slip_angle, load=None, sinkage=None, lateral_ratio=None) -> dict:
    """Forces of the wheel at slip ``slip`` [-] and slip angle ``slip_angle`` [rad], either at
    the quasi-static sinkage for ``load`` [N] or at the given ``sinkage`` [m]. Arrays broadcast.
    ``lateral_ratio`` = |v_y| / (r omega) where the velocities are known (see
    :func:`rover_dyn.terramechanics.wheel_forces_array`)."""
    if (load is None) == (sinkage is None):
        raise ParameterError("load/sinkage", (load, sinkage), "exactly one of load [N] or sinkage [m]", "testbed.evaluate")
    s, b = np.broadcast_arrays(np.atleast_1d(np.asarray(slip, float)), np.atleast_1d(np.asarray(slip_angle, float)))
    if sinkage is None:
        h = quasi_static_sinkage(model, np.broadcast_to(np.asarray(load, float), s.shape), s, b)
    else:
        h = np.broadcast_to(np.asarray(sinkage, float), s.shape).astype(float)
    f = wheel_forces(model, s, b, h, lateral_ratio=lateral_ratio)
    return {"sinkage_m": h, "Fx_N": f.Fx, "Fy_N": f.Fy, "Fy_shear_N": f.Fy_shear,
            "Fy_bulldozing_N": f.Fy_bulldozing, "Fz_N": f.Fz, "T_Nm": f.T, "Mx_Nm": f.Mx, "Mz_Nm": f.Mz}


@dataclass
class SweepResult:
    slips: np.ndarray          # (S,)
    slip_angles_deg: np.ndarray  # (B,)
    load: float
    table: dict                # key -> (B, S) array

    def rows(self):
        for i, bd in enumerate(self.slip_angles_deg):
            for j, s in enumerate(self.slips):
                yield {"slip": float(s), "slip_angle_deg": float(bd), "load_N": self.load,
                       **{k: float(v[i, j]) for k, v in self.table.items()}}


def sweep(model: ContactModel, slips=SEED_SLIPS, slip_angles_deg=SEED_SLIP_ANGLES_DEG, load=SEED_LOAD_N) -> SweepResult:
    """The seed's test-bed sweep: every (slip, slip angle) at quasi-static sinkage for ``load``."""
    slips = np.asarray(slips, float)
    angles = np.asarray(slip_angles_deg, float)
    S, B = np.meshgrid(slips, np.radians(angles))
    res = evaluate(model, S.ravel(), B.ravel(), load=load)
    return SweepResult(slips, angles, float(load), {k: v.reshape(S.shape) for k, v in res.items()})


def model_slip_for_data(data):
    """(slip ratio per eq. 3, lateral ratio |v_y|/(r omega) or None) for measured rows:
    recomputed from rim and carriage speed along the heading when the file has them, else the
    file's own ``slip`` (and the lateral ratio follows from s and beta)."""
    num = data.numeric
    if "rim_speed_m_s" in num and "carriage_speed_m_s" in num:
        rw = num["rim_speed_m_s"]
        V = num["carriage_speed_m_s"]
        vx = V * np.cos(data.slip_angle)
        den = np.maximum(np.maximum(np.abs(rw), np.abs(vx)), 1e-9)
        lat = np.minimum(np.abs(V * np.sin(data.slip_angle)) / np.maximum(rw, 1e-12), 1e12)
        return np.clip((rw - vx) / den, -1.0, 1.0), lat
    return data.slip, None


def compare_measured(model: ContactModel, data) -> dict:
    """Model vs measurement at every measured row. Returns per channel the model values,
    the measured ones and RMSE / bias [N or m]."""
    s, lat = model_slip_for_data(data)
    pred = evaluate(model, s, data.slip_angle, load=data.load, lateral_ratio=lat)
    out = {"slip_model": s, "pred": pred, "channels": {}}
    for ch, meas in data.channels.items():
        if ch not in pred:
            continue
        ok = np.isfinite(meas)
        err = pred[ch][ok] - meas[ok]
        out["channels"][ch] = {"rmse": float(np.sqrt(np.mean(err**2))), "bias": float(np.mean(err)),
                               "max_abs": float(np.max(np.abs(err))), "n": int(ok.sum()),
                               "measured_range": float(np.ptp(meas[ok])) if ok.sum() > 1 else 0.0}
    return out


# ---------------------------------------------------------------------------- output

def write_sweep_csv(result: SweepResult, path: Path) -> Path:
    keys = ["slip", "slip_angle_deg", "load_N", *OUTPUT_KEYS]
    lines = [",".join(keys)]
    for row in result.rows():
        lines.append(",".join(f"{row[k]:.10g}" for k in keys))
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path


def plot_sweep(result: SweepResult, out_dir: Path, measured=None, comparison=None) -> list[Path]:
    """Fx, Fy, sinkage, T against slip for each slip angle; the seed's Fig. 6 force maps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    panels = [("Fx_N", "F_x [N]"), ("Fy_N", "F_y [N]"), ("sinkage_m", "sinkage [mm]"), ("T_Nm", "T [N m]")]
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(result.slip_angles_deg)))
    for ax, (key, label) in zip(axes.ravel(), panels):
        scale = 1e3 if key == "sinkage_m" else 1.0
        for i, bd in enumerate(result.slip_angles_deg):
            ax.plot(result.slips, result.table[key][i] * scale, "-", color=colors[i], label=f"β = {bd:g}°")
        if measured is not None and key in measured.channels:
            s_meas = comparison["slip_model"] if comparison is not None else measured.slip
            sc = ax.scatter(s_meas, measured.channels[key] * scale, c=np.degrees(measured.slip_angle),
                            cmap="viridis", marker="x", s=25, label="measured")
        ax.set_xlabel("slip ratio s")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Virtual single-wheel test bed, load {result.load:g} N")
    p = out_dir / "wheel_sweep.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    # Fig. 6 of the seed: force maps over (s, beta)
    fig = plt.figure(figsize=(11, 4.8), constrained_layout=True)
    S, B = np.meshgrid(result.slips, result.slip_angles_deg)
    for k, (key, label) in enumerate([("Fx_N", "(a) traction force F_x [N]"), ("Fy_N", "(b) side force F_y [N]")]):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_surface(S, B, result.table[key], cmap="viridis", edgecolor="k", linewidth=0.3)
        ax.set_xlabel("slip ratio")
        ax.set_ylabel("slip angle [deg]")
        ax.set_title(label)
    p = out_dir / "wheel_force_maps.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


# ---------------------------------------------------------------------------- CLI

def _model_from_args(args) -> ContactModel:
    soil = soil_preset(args.soil)
    wheel = wheel_preset(args.wheel)
    changes = {}
    if args.wheel_radius_m is not None:
        changes["radius"] = args.wheel_radius_m
    if args.wheel_width_m is not None:
        changes["width"] = args.wheel_width_m
    if args.grouser_height_m is not None:
        changes["grouser_height"] = args.grouser_height_m
    if changes:
        wheel = wheel.replace(name=f"{wheel.name}*", **changes)
    effects = parse_effects(args.effects) if args.effects else ALL_EFFECTS
    if args.no_effects:
        effects = effects - parse_effects(args.no_effects)
    return ContactModel(soil, wheel, effects)


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """Soil / wheel / effect options shared by the commands that build a contact model."""
    p.add_argument("--soil", default="jfr2007", help="soil preset (default: jfr2007)")
    p.add_argument("--wheel", default="seed", help="wheel preset (default: seed, r = 0.09 m, b = 0.11 m)")
    p.add_argument("--wheel-radius-m", type=float, help="wheel radius [m] (overrides the preset)")
    p.add_argument("--wheel-width-m", type=float, help="wheel width [m] (overrides the preset)")
    p.add_argument("--grouser-height-m", type=float, help="grouser height [m]")
    p.add_argument("--effects", help="comma-separated effects to switch on (default: all): " + ",".join(sorted(ALL_EFFECTS)))
    p.add_argument("--no-effects", help="comma-separated effects to switch off")


def register_cli(sub) -> None:
    p = sub.add_parser("wheel", help="virtual single-wheel test bed (seed section IV)",
                       description=__doc__.split("\n\n")[0])
    add_model_arguments(p)
    p.add_argument("--load", type=float, default=None, help="vertical load W [N] (default 64.7; with --measured: the median measured load)")
    p.add_argument("--slip", type=float, help="one operating point: slip ratio s in [-1, 1]")
    p.add_argument("--slip-angle-deg", type=float, default=None, help="one operating point: slip angle [deg]")
    p.add_argument("--sinkage-m", type=float, help="give the sinkage h [m] instead of solving F_z = W")
    p.add_argument("--slips", help="sweep: comma-separated slip ratios (default 0..0.9 by 0.1)")
    p.add_argument("--slip-angles-deg", help="sweep: comma-separated slip angles [deg] (default 0,4,8,12,16)")
    p.add_argument("--rim-speed-m-s", type=float, default=SEED_RIM_SPEED, help="rim speed r omega [m/s] (recorded; the law is rate-independent)")
    p.add_argument("--measured", help="CSV of measured points to overlay (see rover_dyn.wheel_data)")
    p.add_argument("--out", help="output directory for the sweep (CSV, plots)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run_cli)


def _floats(text: str, name: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ParameterError(name, text, "comma-separated numbers", "rover-dyn wheel") from None


def run_cli(args) -> int:
    model = _model_from_args(args)
    measured = comparison = None
    if args.measured:
        from .wheel_data import load_wheel_data
        measured = load_wheel_data(args.measured)
    if args.load is None:
        args.load = float(np.median(measured.load)) if measured is not None else SEED_LOAD_N
    if args.slip is not None or args.sinkage_m is not None:
        s = 0.0 if args.slip is None else args.slip
        beta = math.radians(args.slip_angle_deg or 0.0)
        if args.sinkage_m is not None:
            res = evaluate(model, s, beta, sinkage=args.sinkage_m)
        else:
            res = evaluate(model, s, beta, load=args.load)
        obj = {"soil": model.soil.name, "wheel_radius_m": model.wheel.radius, "wheel_width_m": model.wheel.width,
               "effects": sorted(model.effects), "load_N": args.load if args.sinkage_m is None else None,
               "slip": s, "slip_angle_deg": math.degrees(beta),
               **{k: float(v[0]) for k, v in res.items()}}
        if args.json:
            print(json.dumps(obj))
        else:
            for k, v in obj.items():
                print(f"{k:>18}: {v}")
        return 0
    slips = _floats(args.slips, "--slips") if args.slips else SEED_SLIPS
    angles = _floats(args.slip_angles_deg, "--slip-angles-deg") if args.slip_angles_deg else SEED_SLIP_ANGLES_DEG
    result = sweep(model, slips, angles, args.load)
    if measured is not None:
        comparison = compare_measured(model, measured)
    summary = {"soil": model.soil.name, "wheel_radius_m": model.wheel.radius, "wheel_width_m": model.wheel.width,
               "effects": sorted(model.effects), "load_N": args.load, "rim_speed_m_s": args.rim_speed_m_s,
               "n_points": int(result.slips.size * result.slip_angles_deg.size)}
    if comparison is not None:
        summary["measured"] = {"file": args.measured, "errors": comparison["channels"],
                               "slip_recomputed_along_heading": bool(
                                   "rim_speed_m_s" in measured.numeric and "carriage_speed_m_s" in measured.numeric)}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_sweep_csv(result, out / "wheel_sweep.csv")
        plot_sweep(result, out, measured, comparison)
        write_text_atomic(out / "wheel_summary.json", json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"single-wheel sweep: {summary['n_points']} points, soil {model.soil.name}, load {args.load} N")
        if comparison is not None:
            print(f"{'channel':>10} {'n':>4} {'RMSE':>10} {'bias':>10} {'max|err|':>10} {'range':>10}")
            for ch, e in comparison["channels"].items():
                print(f"{ch:>10} {e['n']:>4} {e['rmse']:>10.4g} {e['bias']:>10.4g} {e['max_abs']:>10.4g} {e['measured_range']:>10.4g}")
        if args.out:
            print(f"wrote {args.out}/wheel_sweep.csv, wheel_sweep.png, wheel_force_maps.png, wheel_summary.json")
    return 0
