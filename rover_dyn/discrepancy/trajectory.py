"""Rover-level discrepancy on trajectory logs, by multiple shooting.

A log gives time, the planar pose of the base (x, y, yaw) and the commands (wheel spin
rates, steering angles). A long free run diverges and hides the signal, so the log is cut
into short segments (discrepancy notes, "Trajectory logs"): each segment starts from the
*measured* state and is driven by the measured commands:

* state at the segment start: base at the logged (x, y, yaw), placed on the terrain with
  the lowest wheel at the quasi-static sinkage of the mean wheel load; base velocity from
  central differences of the logged pose (body frame: v_x, v_y, yaw rate); wheel joints
  spinning at the commanded rate, steering at the commanded angle; roll, pitch, vertical
  velocity zero; the drive loops' integral state zero;
* a pre-roll of ``preroll_s`` lets the unobserved states (sinkage, motor integral, wheel
  slip) settle; the comparison uses the motion *after* it, relative to the pose at its
  end: (dx, dy) in the base frame at that instant and dyaw, sampled every ``sample_s``
  over ``segment_s``. The same is taken from the log, with the reference pose from a
  local linear fit over +-50 ms (its noise would be common to the whole segment).

Residuals are in noise units; the pose noise is estimated from the log (robust
difference-based estimate along time, as for the test-bed data) unless given.

Candidates: every library effect not in the baseline, switched on with its parameter on a
grid of multiples of the registry's typical value (one direction per effect: a rollout per
grid point and segment is the expensive part, so there is no continuous refit of the
soil; the soil comes from the test-bed calibration, which is the prior of the notes).
Selection is by leave-one-segment-out: the grid value is chosen on the other segments and
scored on the left-out one. The gates follow the single-wheel workflow: the information
criterion (>= 10), out-of-segment error drop (>= 3 %) and wins in >= 70 % of the segments,
no pose channel worse by > 2 % (beyond two paired standard errors) with at least one
improving, and bootstrap stability over segments (>= 70 %). One effect at most is named
per run (forward selection at the rover level is left to repeated runs).
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError, ParameterError
from ..terramechanics import EFFECTS, ContactModel, parse_effects, quasi_static_sinkage
from . import parameters as P
from .data import Group, _gss_noise

CHANNELS = ("dx_m", "dy_m", "dyaw_rad")


@dataclass
class TrajectoryLog:
    """A rover log. Shapes: t (N,) [s], pose (N, 3) [m, m, rad], omega (N, W) [rad/s],
    steer (N, S) [rad] (S steer joints, ``Vehicle.steer_joints`` order)."""

    t: np.ndarray
    pose: np.ndarray
    omega: np.ndarray
    steer: np.ndarray
    path: str = ""


def write_log(log: TrajectoryLog, vehicle, path) -> None:
    """Write a log CSV: t_s, x_m, y_m, yaw_rad, omega_<wheel>_rad_s..., steer_<joint>_deg..."""
    cols = ["t_s", "x_m", "y_m", "yaw_rad"] + [f"omega_{w}_rad_s" for w in vehicle.wheel_names] + \
        [f"steer_{j}_deg" for j in vehicle.steer_joints]
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(cols)
        for k in range(log.t.size):
            wr.writerow([f"{v:.10g}" for v in [log.t[k], *log.pose[k], *log.omega[k], *np.degrees(log.steer[k])]])


def load_log(path, vehicle) -> TrajectoryLog:
    """Read and validate a log CSV (errors name the column and the 1-based data row).

    Commands: per wheel ``omega_<wheel>_rad_s`` or one ``wheel_speed_rad_s`` column; per
    steer joint ``steer_<joint>_deg`` or one ``steer_deg`` column (applied to every steer
    joint); no steering column means 0.
    """
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file")
    with open(path, newline="") as fh:
        rd = csv.DictReader(fh)
        header = [h.strip() for h in (rd.fieldnames or [])]
        rows = [{k.strip(): (v or "").strip() for k, v in r.items() if k is not None} for r in rd]
    for c in ("t_s", "x_m", "y_m", "yaw_rad"):
        if c not in header:
            raise DataError(f"{path}: missing required column {c!r} (columns: {', '.join(header)})")
    if len(rows) < 10:
        raise DataError(f"{path}: {len(rows)} rows; need at least 10")

    def col(name):
        out = np.empty(len(rows))
        for i, r in enumerate(rows, start=1):
            txt = r.get(name, "")
            try:
                v = float(txt)
            except ValueError:
                raise DataError(f"{path}: column {name!r}, row {i}: {txt!r} is not a number") from None
            if not math.isfinite(v):
                raise DataError(f"{path}: column {name!r}, row {i}: value {txt!r} is not finite (NaN/inf)")
            out[i - 1] = v
        return out

    t = col("t_s")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise DataError(f"{path}: column 't_s', row {int(bad[0]) + 2}: time does not increase")
    pose = np.column_stack([col("x_m"), col("y_m"), col("yaw_rad")])
    W = len(vehicle.wheel_names)
    if all(f"omega_{w}_rad_s" in header for w in vehicle.wheel_names):
        omega = np.column_stack([col(f"omega_{w}_rad_s") for w in vehicle.wheel_names])
    elif "wheel_speed_rad_s" in header:
        omega = np.tile(col("wheel_speed_rad_s")[:, None], (1, W))
    else:
        raise DataError(f"{path}: no wheel-speed command: need 'wheel_speed_rad_s' or "
                        + ", ".join(f"'omega_{w}_rad_s'" for w in vehicle.wheel_names))
    S = len(vehicle.steer_joints)
    if S and all(f"steer_{j}_deg" in header for j in vehicle.steer_joints):
        steer = np.radians(np.column_stack([col(f"steer_{j}_deg") for j in vehicle.steer_joints]))
    elif "steer_deg" in header:
        steer = np.radians(np.tile(col("steer_deg")[:, None], (1, S)))
    else:
        steer = np.zeros((t.size, S))
    return TrajectoryLog(t, pose, omega, steer, str(path))


def log_from_trajectory(traj, omega_cmd, steer_cmd_rad) -> TrajectoryLog:
    """A log (pose + constant commands) from a simulated :class:`~rover_dyn.trajectory.Trajectory`."""
    n = traj.n_samples
    W, S = len(traj.wheel_names), len(steer_cmd_rad)
    return TrajectoryLog(traj.t.copy(), traj.base_pose_planar(), np.broadcast_to(np.asarray(omega_cmd, float), (n, W)).copy(),
                         np.broadcast_to(np.asarray(steer_cmd_rad, float), (n, S)).copy(), "simulated")


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _relative(pose_ref, pose):
    """(dx, dy) of ``pose`` in the frame of ``pose_ref`` and dyaw."""
    c, s = math.cos(pose_ref[2]), math.sin(pose_ref[2])
    dx, dy = pose[..., 0] - pose_ref[0], pose[..., 1] - pose_ref[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(pose[..., 2] - pose_ref[2])], axis=-1)


class Shooter:
    """Multiple shooting of a rover model against a log."""

    def __init__(self, log: TrajectoryLog, urdf, soil, wheel=None, terrain=None, dt=1e-3, integrator="semi_implicit",
                 segment_s=1.0, preroll_s=0.3, sample_s=0.25, max_segments=None, gains=None):
        from ..rollout import VERTICAL_DAMPING
        from ..soil import WheelParameters, soil_preset
        from ..vehicle import Vehicle, load_vehicle
        self.vehicle = urdf if isinstance(urdf, Vehicle) else load_vehicle(urdf)
        self.log = log
        self.soil = soil_preset(soil) if isinstance(soil, str) else soil
        w0 = self.vehicle.wheels[0]
        self.wheel = wheel or WheelParameters(radius=w0.radius, width=w0.width, name="urdf wheel")
        self.terrain, self.dt, self.integrator = terrain, dt, integrator
        self.segment_s, self.preroll_s, self.sample_s = segment_s, preroll_s, sample_s
        self.damping = VERTICAL_DAMPING
        self.gains = gains
        span = preroll_s + segment_s
        starts = []
        t0 = log.t[0] + 0.05  # central differences need a neighbour
        while t0 + span <= log.t[-1] - 1e-9:
            starts.append(t0)
            t0 += span
        if max_segments:
            starts = starts[:max_segments]
        if len(starts) < 3:
            raise DataError(f"{log.path}: {log.t[-1] - log.t[0]:.3g} s of log gives {len(starts)} segments of "
                            f"{span:g} s; need at least 3 (shorter --segment-s or a longer log)")
        self.starts = np.array(starts)
        self.n_samples = int(round(segment_s / sample_s))

    def measured(self) -> np.ndarray:
        """(n_seg, n_samples, 3) relative motion from the log."""
        out = np.empty((self.starts.size, self.n_samples, 3))
        pose = self.log.pose.copy()
        pose[:, 2] = np.unwrap(pose[:, 2])
        interp = lambda tq: np.array([np.interp(tq, self.log.t, pose[:, i]) for i in range(3)])  # noqa: E731
        for j, t0 in enumerate(self.starts):
            ref = self._smoothed(pose, t0 + self.preroll_s)
            ts = t0 + self.preroll_s + self.sample_s * np.arange(1, self.n_samples + 1)
            out[j] = _relative(ref, np.stack([interp(t) for t in ts]))
        return out

    #: Half-width [s] of the local linear fit that gives the reference pose of a segment.
    REF_HALF_WINDOW = 0.05

    def _smoothed(self, pose, tq):
        """Pose at tq from a local linear fit over +-REF_HALF_WINDOW (the reference of every
        sample of a segment: its noise would otherwise be common to all of them)."""
        t = self.log.t
        sel = np.flatnonzero(np.abs(t - tq) <= self.REF_HALF_WINDOW)
        if sel.size < 3:
            return np.array([np.interp(tq, t, pose[:, i]) for i in range(3)])
        A = np.column_stack([np.ones(sel.size), t[sel] - tq])
        coef, *_ = np.linalg.lstsq(A, pose[sel], rcond=None)
        return coef[0]

    def _start_state(self, system, t0):
        import pinocchio as pin  # noqa: F401
        log, veh = self.log, self.vehicle
        k = int(np.clip(np.searchsorted(log.t, t0), 1, log.t.size - 2))
        dtl = log.t[k + 1] - log.t[k - 1]
        pose = np.array([np.interp(t0, log.t, log.pose[:, i]) for i in range(3)])
        vel_w = (log.pose[k + 1] - log.pose[k - 1]) / dtl
        vel_w[2] = _wrap(log.pose[k + 1, 2] - log.pose[k - 1, 2]) / dtl
        c, s = math.cos(pose[2]), math.sin(pose[2])
        steer = log.steer[k]
        q = veh.q_reference.copy()
        for j, d in zip(veh.steer_joints, steer):
            q[veh.joint_index_q(j)] = d
        load = veh.mass * 9.81 / system.W
        try:
            h0 = float(quasi_static_sinkage(system.contact, load)[0])
        except ParameterError:
            h0 = 0.0
        q = veh.q_on_ground(system.terrain, sinkage=h0, q=q, xy=(pose[0], pose[1]), yaw=pose[2])
        v = np.zeros(system.nv)
        v[0] = c * vel_w[0] + s * vel_w[1]
        v[1] = -s * vel_w[0] + c * vel_w[1]
        v[5] = vel_w[2]
        for i, w in enumerate(veh.wheels):
            v[w.idx_v] = w.spin_sign * log.omega[k, i]
        return q, v, k

    def simulate(self, soil, wheel, effects) -> np.ndarray:
        """(n_seg, n_samples, 3) predicted relative motion (NaN rows if a segment diverges)."""
        from ..control import Controller
        from ..errors import DivergenceError
        from ..rollout import RoverSystem, run
        from ..terrain import parse_terrain
        contact = ContactModel(soil, wheel, effects)
        out = np.full((self.starts.size, self.n_samples, 3), np.nan)
        log = self.log
        for j, t0 in enumerate(self.starts):
            k = int(np.clip(np.searchsorted(log.t, t0), 1, log.t.size - 2))
            ctrl = Controller(self.vehicle, [float(w) for w in log.omega[k]], [float(d) for d in log.steer[k]], self.gains)
            system = RoverSystem(self.vehicle, contact, parse_terrain(self.terrain), ctrl, self.damping)
            q, v, _ = self._start_state(system, t0)
            try:
                q, v, _ = run(system, q, v, t0, self.preroll_s, self.dt, self.integrator)
                ref = self._pose(q)
                poses = []
                t = t0 + self.preroll_s
                for _ in range(self.n_samples):
                    q, v, _ = run(system, q, v, t, self.sample_s, self.dt, self.integrator)
                    t += self.sample_s
                    poses.append(self._pose(q))
                out[j] = _relative(ref, np.array(poses))
            except DivergenceError:
                pass
        return out

    @staticmethod
    def _pose(q):
        qx, qy, qz, qw = q[3:7]
        return np.array([q[0], q[1], math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))])


def calibration_from_report(path, soil, wheel=None):
    """(soil, wheel, effects) of the final model of a single-wheel ``report.json``: the
    test-bed calibration used as the prior of the rover-level diagnosis (an effect named
    on the test bed is then exactly the effect that is simulated)."""
    import json as _json
    from ..soil import soil_preset
    try:
        rep = _json.loads(Path(path).read_text())
        fit = rep["final_fit"]
        sg = fit["soil_first_group"]
    except (OSError, ValueError, KeyError) as exc:
        raise DataError(f"{path}: not a single-wheel diagnosis report ({exc})") from None
    soil = soil_preset(soil) if isinstance(soil, str) else soil
    ch = dict(c=sg["c_Pa"], phi=math.radians(sg["phi_deg"]), k_c=sg["k_c"], k_phi=sg["k_phi"], n=sg["n"],
              k_x0=sg["k_x0_m"], k_y0=soil.k_y0 * sg["k_x0_m"] / soil.k_x0)
    w_ch = {}
    for eff, d in fit["effect_parameters"].items():
        reg = d["registry"]
        for k in ("bulldozing_scale", "lam", "a1", "n1", "k_x1", "k_y1"):
            if k in reg:
                ch[k] = reg[k]
        if "k_y0_minus_k_x0" in reg:
            ch["k_y0"] = ch["k_x0"] + reg["k_y0_minus_k_x0"]
        if "grouser_height" in reg:
            w_ch.update(grouser_height=reg["grouser_height"], grouser_shear_factor=1.0)
    soil = soil.replace(**ch)
    if wheel is not None and w_ch:
        wheel = wheel.replace(**w_ch)
    effects = frozenset(rep["baseline_effects"]) | frozenset(rep["added_effects"])
    return soil, wheel, effects


def pose_noise(log: TrajectoryLog) -> tuple[np.ndarray, str]:
    """Noise std of (x, y, yaw) from the log: robust difference-based estimate along time."""
    pose = log.pose.copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    series = np.zeros(log.t.size, dtype=int)
    out = []
    for i in range(3):
        est, _ = _gss_noise(log.t, pose[:, i], series)
        out.append(est if est and est > 0 else (1e-4 if i < 2 else 1e-4))
    return np.array(out), "difference-based estimate along time (Gasser-Sargent-Steinberg, robust MAD)"


def diagnose_trajectory(log: TrajectoryLog, urdf, soil="jfr2007", baseline_effects=(), candidates=None,
                        grid=(0.5, 1.0), noise=None, n_bootstrap=200, seed=0, **shooter_kw) -> dict:
    """Run the rover-level workflow; returns a JSON-ready result (see the module docstring).

    ``grid``: multiples of each effect's typical parameter vector tried (0 = baseline).
    ``noise``: (sigma_x [m], sigma_y [m], sigma_yaw [rad]) of the logged pose, or None to
    estimate it from the log.
    """
    t_start = time.perf_counter()
    base_eff = parse_effects(baseline_effects or [])
    sh = Shooter(log, urdf, soil, **shooter_kw)
    if noise is None:
        sig, noise_method = pose_noise(log)
    else:
        sig, noise_method = np.asarray(noise, dtype=float), "given"
    sig_rel = sig * math.sqrt(1.0 + 0.25)  # a relative motion differences a pose and a smoothed reference
    meas = sh.measured()
    groups = [Group(sh.soil, sh.wheel, np.arange(1))]
    lib = [e for e in EFFECTS if e not in base_eff]
    if candidates is not None:
        lib = [e for e in lib if e in set(candidates)]

    def z_of(pred):
        return (pred - meas) / sig_rel

    pred0 = sh.simulate(sh.soil, sh.wheel, base_eff)
    z0 = z_of(pred0)
    evals = {}
    for e in lib:
        params = P.nuisance_parameters(groups) + P.effect_parameters(e, groups)
        zs = []
        for a in grid:
            x = np.array([0.0] * 5 + [a * p.typical for p in params[5:]])
            x = np.clip(x, P.as_array(params, "lower"), P.as_array(params, "upper"))
            (soil_e, wheel_e), = P.apply(groups, params, x, base_eff | {e})
            zs.append(z_of(sh.simulate(soil_e, wheel_e, base_eff | {e})))
        evals[e] = np.stack(zs)  # (n_grid, n_seg, n_samples, 3)
    n_seg = sh.starts.size

    def seg_cost(z):  # (..., n_seg, n_samples, 3) -> (..., n_seg)
        return np.nansum(z**2, axis=(-1, -2))

    c0 = seg_cost(z0)
    m = int(np.isfinite(z0).sum())
    rss0 = {ch: float(np.nansum(z0[..., i] ** 2)) for i, ch in enumerate(CHANNELS)}
    results = {}
    for e, Z in evals.items():
        C = seg_cost(Z)  # (n_grid, n_seg)
        k_all = int(np.argmin(C.sum(axis=1)))
        oof = np.empty(n_seg)
        oof_z = np.empty_like(z0)
        for j in range(n_seg):
            others = np.delete(np.arange(n_seg), j)
            kj = int(np.argmin(C[:, others].sum(axis=1)))
            oof[j] = C[kj, j]
            oof_z[j] = Z[kj, j]
        rss1 = {ch: float(np.nansum(Z[k_all][..., i] ** 2)) for i, ch in enumerate(CHANNELS)}
        n_ch = {ch: int(np.isfinite(z0[..., i]).sum()) for i, ch in enumerate(CHANNELS)}
        ic0 = sum(n_ch[c] * math.log(max(rss0[c], 1e-300) / n_ch[c]) for c in CHANNELS)
        ic1 = sum(n_ch[c] * math.log(max(rss1[c], 1e-300) / n_ch[c]) for c in CHANNELS) + math.log(m)
        err0, err1 = math.sqrt(c0.sum() / m), math.sqrt(oof.sum() / m)
        drop = 1 - err1 / err0
        wins = int(np.sum(oof < c0))
        ch_change, sig_rise = {}, {}
        for i, ch in enumerate(CHANNELS):
            a = np.nansum(z0[..., i] ** 2)
            b = np.nansum(oof_z[..., i] ** 2)
            ch_change[ch] = math.sqrt(b / a) - 1 if a > 0 else 0.0
            # paired per segment (samples of one segment share its start state)
            d = np.nansum(oof_z[..., i] ** 2 - z0[..., i] ** 2, axis=-1)
            tstat = d.mean() / (d.std(ddof=1) / math.sqrt(d.size)) if d.size > 2 and d.std() > 0 else 0.0
            sig_rise[ch] = tstat > 2
        gates = {
            "information_criterion": {"passed": ic0 - ic1 >= 10, "text": f"BIC improves by {ic0 - ic1:.1f} (needs >= 10)"},
            "out_of_segment": {"passed": drop >= 0.03, "text": f"leave-one-segment-out error {err0:.3g} -> {err1:.3g} ({100 * drop:+.1f} %, needs >= 3 %)"},
            "segments": {"passed": wins >= math.ceil(0.7 * n_seg), "text": f"better in {wins} of {n_seg} segments (needs {math.ceil(0.7 * n_seg)})"},
            "channels": {"passed": all(v <= 0.02 or not sig_rise[c] for c, v in ch_change.items()) and min(ch_change.values()) < -0.02,
                         "text": ", ".join(f"{c} {100 * v:+.1f} %" for c, v in ch_change.items())},
        }
        results[e] = {"name": e, "grid_multiple": float(grid[k_all]), "oof_error": err1, "delta_ic": ic0 - ic1,
                      "seg_oof": oof, "gates": gates, "channel_change": ch_change}
    passing = sorted([e for e, r in results.items() if all(g["passed"] for g in r["gates"].values())],
                     key=lambda e: results[e]["oof_error"])
    rng = np.random.default_rng(seed)
    named = None
    if passing:
        best = passing[0]
        names = ["<baseline>"] + list(results)
        L = np.vstack([c0] + [results[e]["seg_oof"] for e in results])
        wins = sum(names[int(np.argmin(L[:, idx].sum(axis=1)))] == best
                   for idx in (rng.integers(0, n_seg, n_seg) for _ in range(n_bootstrap)))
        stab = wins / n_bootstrap
        results[best]["gates"]["bootstrap"] = {"passed": stab >= 0.7, "text": f"wins {100 * stab:.0f} % of bootstrap resamples of segments (needs 70 %)"}
        if stab >= 0.7:
            named = best
    err0 = math.sqrt(c0.sum() / m)

    def rms(z, i):
        v = z[..., i]
        return float(np.sqrt(np.nanmean(v**2)))
    before = {c: rms(z0, i) * sig_rel[i] for i, c in enumerate(CHANNELS)}
    if named:
        r = results[named]
        # out-of-segment predictions of the named model
        Z = evals[named]
        C = seg_cost(Z)
        oof_z = np.stack([Z[int(np.argmin(C[:, np.delete(np.arange(n_seg), j)].sum(axis=1))), j] for j in range(n_seg)])
        after = {c: rms(oof_z, i) * sig_rel[i] for i, c in enumerate(CHANNELS)}
    else:
        after = dict(before)
    cands = []
    for e, r in results.items():
        failed = [k for k, g in r["gates"].items() if not g["passed"]]
        outcome = "named" if e == named else ("failed_gates" if failed else "lost")
        why = ("passed every gate" if e == named else "; ".join(f"{k}: {r['gates'][k]['text']}" for k in failed)
               if failed else f"passed the gates but {named} fits better")
        cands.append({"name": e, "score": -r["oof_error"], "out_of_segment_error": r["oof_error"],
                      "delta_ic": r["delta_ic"], "grid_multiple": r["grid_multiple"], "outcome": outcome, "why": why,
                      "gates": r["gates"]})
    cands.sort(key=lambda d: d["out_of_segment_error"])
    return {"data": log.path, "n_segments": int(n_seg), "segment_s": sh.segment_s, "preroll_s": sh.preroll_s,
            "sample_s": sh.sample_s, "channels": list(CHANNELS), "baseline_effects": sorted(base_eff),
            "added_effects": [named] if named else [],
            "heldout_rmse_before": before, "heldout_rmse_after": after,
            "heldout_note": "leave-one-segment-out: each segment scored with the grid value chosen on the others",
            "out_of_segment_error_before": err0,
            "out_of_segment_error_after": results[named]["oof_error"] if named else err0,
            "noise_estimate": dict(zip(("x_m", "y_m", "yaw_rad"), map(float, sig))), "noise_method": noise_method,
            "candidates": cands, "grid": list(grid), "seconds": round(time.perf_counter() - t_start, 1),
            "segment_cost_before": c0.tolist(),
            "segment_cost_after": (results[named]["seg_oof"].tolist() if named else c0.tolist())}


def _markdown(res: dict) -> str:
    L = [f"# Trajectory discrepancy report: {Path(str(res['data'])).name}\n",
         f"- Baseline effects: {', '.join(res['baseline_effects']) or '(none)'}",
         f"- Added effects: {', '.join(res['added_effects']) or '(none)'}",
         f"- {res['n_segments']} segments: pre-roll {res['preroll_s']} s, compared over {res['segment_s']} s every {res['sample_s']} s; {res['heldout_note']}",
         f"- Noise ({res['noise_method']}): " + ", ".join(f"{k} = {v:.3g}" for k, v in res["noise_estimate"].items()), "",
         "| channel | RMSE before | RMSE after |", "|---|---|---|"]
    for c in res["channels"]:
        L.append(f"| {c} | {res['heldout_rmse_before'][c]:.4g} | {res['heldout_rmse_after'][c]:.4g} |")
    L += ["", "| candidate | out-of-segment error | ΔBIC | grid multiple | outcome | why |", "|---|---|---|---|---|---|"]
    for d in res["candidates"]:
        L.append(f"| {d['name']} | {d['out_of_segment_error']:.3g} | {d['delta_ic']:.1f} | {d['grid_multiple']:g} | {d['outcome']} | {d['why']} |")
    L.append("\n![segments](segments.png)\n")
    return "\n".join(L)


def _plot(res: dict, folder: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.5))
    n = res["n_segments"]
    x = np.arange(n)
    ax.bar(x - 0.2, res["segment_cost_before"], 0.4, label="baseline")
    ax.bar(x + 0.2, res["segment_cost_after"], 0.4, label="with " + (", ".join(res["added_effects"]) or "nothing named"))
    ax.set_xlabel("segment")
    ax.set_ylabel("sum of squared residuals [noise units]")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(folder / "segments.png", dpi=90)
    plt.close(fig)


def write_trajectory_reports(res: dict, out_dir) -> Path:
    from .report import write_atomically
    from .workflow import _jsonable

    def write(tmp):
        (tmp / "report.json").write_text(json.dumps(_jsonable(res), indent=2, allow_nan=False))
        (tmp / "report.md").write_text(_markdown(res))
        _plot(res, tmp)
    return write_atomically(out_dir, write)


def run_cli(args) -> int:
    from ..vehicle import load_vehicle
    from .workflow import _jsonable
    vehicle = load_vehicle(args.urdf)
    log = load_log(args.log, vehicle)
    soil, base, wheel = args.soil, args.baseline_effects, None
    if args.calibration:
        from ..soil import WheelParameters
        w0 = vehicle.wheels[0]
        soil, wheel, base = calibration_from_report(args.calibration, args.soil,
                                                    WheelParameters(radius=w0.radius, width=w0.width, name="urdf wheel"))
        if args.baseline_effects:
            base = parse_effects(args.baseline_effects)
    cands = [c.strip() for c in args.candidates.split(",")] if args.candidates else None
    grid = tuple(float(g) for g in args.grid.split(","))
    noise = tuple(float(v) for v in args.pose_noise.split(",")) if args.pose_noise else None
    res = diagnose_trajectory(log, vehicle, soil=soil, baseline_effects=base, candidates=cands,
                              grid=grid, noise=noise, dt=args.dt, segment_s=args.segment_s, preroll_s=args.preroll_s,
                              sample_s=args.sample_s, max_segments=args.max_segments, wheel=wheel,
                              integrator=args.integrator)
    res = _jsonable(res)
    if args.out:
        write_trajectory_reports(res, args.out)
    if args.json:
        print(json.dumps(res, allow_nan=False))
    else:
        print(f"{Path(args.log).name}: added {res['added_effects'] or 'nothing'}")
        for c in res["channels"]:
            print(f"  {c:9s} RMSE {res['heldout_rmse_before'][c]:.4g} -> {res['heldout_rmse_after'][c]:.4g}")
        for d in res["candidates"]:
            print(f"  candidate {d['name']:18s} {d['outcome']:13s} {d['why']}")
    return 0


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("diagnose-trajectory", help="name the effects missing from the rover model, from trajectory logs",
                              description="Multiple shooting of the all-wheel model against a pose + commands log.")
    p.add_argument("log", help="CSV: t_s, x_m, y_m, yaw_rad, omega_<wheel>_rad_s (or wheel_speed_rad_s), steer_<joint>_deg (or steer_deg)")
    p.add_argument("--urdf", default="urdf/rover4.urdf")
    p.add_argument("--soil", default="jfr2007", help="soil preset (the test-bed calibration)")
    p.add_argument("--baseline-effects", default="",
                   help="effects on in the baseline (default: none, or those of --calibration)")
    p.add_argument("--calibration", metavar="REPORT.json",
                   help="single-wheel diagnosis report: its calibrated soil and final effects are the prior")
    p.add_argument("--integrator", default="semi_implicit")
    p.add_argument("--candidates", help="restrict the candidate effects (comma-separated)")
    p.add_argument("--grid", default="0.5,1.0", help="multiples of each effect's typical parameters to try")
    p.add_argument("--pose-noise", help="sigma_x,sigma_y,sigma_yaw [m, m, rad] (default: estimated from the log)")
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--segment-s", type=float, default=1.0)
    p.add_argument("--preroll-s", type=float, default=0.3)
    p.add_argument("--sample-s", type=float, default=0.25)
    p.add_argument("--max-segments", type=int)
    p.add_argument("--out")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_cli)
