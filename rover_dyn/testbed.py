"""The virtual single-wheel test bed (seed, section IV); its command is ``rover-dyn wheel``
(:mod:`rover_dyn.cli.wheel`), its figures :mod:`rover_dyn.plots.testbed`.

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

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .terramechanics import ContactModel, WheelForces, quasi_static_sinkage, wheel_forces_array
from .terramechanics.slip import advance_faded

SEED_SLIPS = tuple(round(0.1 * i, 1) for i in range(10))
SEED_SLIP_ANGLES_DEG = (0.0, 4.0, 8.0, 12.0, 16.0)
SEED_LOAD_N = 64.7
SEED_RIM_SPEED = 0.036

#: Floor [m/s] of the speed in the denominator of the slip ratio (eq. 3) of measured rows.
SPEED_FLOOR_M_S = 1e-9
#: Floor [m/s] of the rim speed, and cap of |v_y| / (r omega), for a wheel that barely turns.
RIM_SPEED_FLOOR_M_S = 1e-12
LATERAL_RATIO_CAP = 1e12

OUTPUT_KEYS = ("sinkage_m", "Fx_N", "Fy_N", "Fy_shear_N", "Fy_bulldozing_N", "Fz_N", "T_Nm", "Mx_Nm", "Mz_Nm")


def evaluate(
    model: ContactModel, slip, slip_angle, load=None, sinkage=None, lateral_ratio=None, advance_speed=None
) -> dict:
    """Forces of the wheel at slip ``slip`` [-] and slip angle ``slip_angle`` [rad], either at
    the quasi-static sinkage for ``load`` [N] or at the given ``sinkage`` [m]. Scalars and
    1-D arrays broadcast (a 2-D grid is a ParameterError: ravel it first).
    ``lateral_ratio`` = |v_y| / (r omega) where the velocities are known (see
    :func:`rover_dyn.terramechanics.wheel_forces_array`), used for the sinkage and the forces.
    ``advance_speed`` = |v_x| [m/s] of the wheel centre along its heading where known: below
    a few mm/s the rolling resistance fades as in the rollouts
    (:func:`rover_dyn.terramechanics.slip.advance_faded`). A given sinkage must be finite and
    >= 0 (0: the wheel just touches the soil, no contact forces)."""
    if (load is None) == (sinkage is None):
        raise ParameterError(
            "load/sinkage", (load, sinkage), "exactly one of load [N] or sinkage [m]", "testbed.evaluate"
        )
    s, b = np.broadcast_arrays(np.atleast_1d(np.asarray(slip, float)), np.atleast_1d(np.asarray(slip_angle, float)))
    if sinkage is None:
        h = quasi_static_sinkage(
            model, np.broadcast_to(np.asarray(load, float), s.shape), s, b, lateral_ratio=lateral_ratio
        )
    else:
        h = np.broadcast_to(np.asarray(sinkage, float), s.shape).astype(float)
        if not (np.isfinite(h).all() and (h >= 0).all()):
            bad = h[~(np.isfinite(h) & (h >= 0))][0]
            raise ParameterError("sinkage", float(bad), "finite, >= 0 [m] (0: no contact)", "testbed.evaluate")
    arr = wheel_forces_array(model, s, b, h, lateral_ratio=lateral_ratio)
    f = WheelForces.from_array(advance_faded(model, arr, b, h, advance_speed, lateral_ratio=lateral_ratio))
    return {
        "sinkage_m": h,
        "Fx_N": f.Fx,
        "Fy_N": f.Fy,
        "Fy_shear_N": f.Fy_shear,
        "Fy_bulldozing_N": f.Fy_bulldozing,
        "Fz_N": f.Fz,
        "T_Nm": f.T,
        "Mx_Nm": f.Mx,
        "Mz_Nm": f.Mz,
    }


@dataclass
class SweepResult:
    slips: np.ndarray  # (S,)
    slip_angles_deg: np.ndarray  # (B,)
    load: float
    table: dict  # key -> (B, S) array

    def rows(self):
        for i, bd in enumerate(self.slip_angles_deg):
            for j, s in enumerate(self.slips):
                yield {
                    "slip": float(s),
                    "slip_angle_deg": float(bd),
                    "load_N": self.load,
                    **{k: float(v[i, j]) for k, v in self.table.items()},
                }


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
        den = np.maximum(np.maximum(np.abs(rw), np.abs(vx)), SPEED_FLOOR_M_S)
        lat = np.minimum(np.abs(V * np.sin(data.slip_angle)) / np.maximum(rw, RIM_SPEED_FLOOR_M_S), LATERAL_RATIO_CAP)
        return np.clip((rw - vx) / den, -1.0, 1.0), lat
    return data.slip, None


def compare_measured(model: ContactModel, data) -> dict:
    """Model vs measurement at every measured row. Returns per channel the model values,
    the measured ones and RMSE / bias [N or m]."""
    s, lat = model_slip_for_data(data)
    pred = evaluate(model, s, data.slip_angle, load=data.load, lateral_ratio=lat, advance_speed=data.advance_speed())
    out = {"slip_model": s, "pred": pred, "channels": {}}
    for ch, meas in data.channels.items():
        if ch not in pred:
            continue
        ok = np.isfinite(meas)
        err = pred[ch][ok] - meas[ok]
        out["channels"][ch] = {
            "rmse": float(np.sqrt(np.mean(err**2))),
            "bias": float(np.mean(err)),
            "max_abs": float(np.max(np.abs(err))),
            "n": int(ok.sum()),
            "measured_range": float(np.ptp(meas[ok])) if ok.sum() > 1 else 0.0,
        }
    return out


#: Largest number of passes of :func:`multi_pass`.
MAX_PASSES = 100
MULTI_PASS_KEYS = ("z_u_m", "sinkage_m", "increment_m", "rut_depth_m", "Fx_N", "Fy_N", "Fz_N", "T_Nm")


def multi_pass(
    model: ContactModel,
    passes: int,
    slip: float = 0.0,
    slip_angle: float = 0.0,
    load: float = SEED_LOAD_N,
    k0: float | None = None,
    au: float | None = None,
    shear_origin: str = "surface",
) -> dict:
    """The multi-pass test: the wheel driven ``passes`` times along the same track at slip
    ``slip`` [-], slip angle ``slip_angle`` [rad] and load ``load`` [N], each pass at its
    quasi-static sinkage on the soil the earlier passes left (the soil memory of
    :mod:`rover_dyn.terramechanics.memory`: pass i meets soil pressed to z_u = the deepest
    sinkage of passes 1..i-1, the bottom-dead-centre depth each pass leaves along the track).

    Returns per pass (arrays of length ``passes``): ``z_u_m`` (memory met), ``sinkage_m``
    (below the original surface), ``increment_m`` (sinkage minus the deepest earlier one),
    ``rut_depth_m`` (the rut floor after the pass: sinkage minus the elastic rebound),
    ``Fx_N``, ``Fy_N``, ``Fz_N``, ``T_Nm`` (eqs. 11–18 in the paper's conventions). Pass 1 is
    today's single-pass model exactly (z_u = 0).
    """
    from .terramechanics.memory import AU_DEFAULT, K0_DEFAULT
    from .terramechanics.multipass import forces_with_memory, rut_floor, sinkage_with_memory

    if not (isinstance(passes, int) and 1 <= passes <= MAX_PASSES):
        raise ParameterError("passes", passes, f"an integer in [1, {MAX_PASSES}]", "testbed.multi_pass")
    k0 = K0_DEFAULT if k0 is None else k0
    au = AU_DEFAULT if au is None else au
    out = {k: np.zeros(passes) for k in MULTI_PASS_KEYS}
    z_u = 0.0
    for i in range(passes):
        h = float(sinkage_with_memory(model, load, slip, slip_angle, z_u, k0, au, shear_origin)[0])
        f = forces_with_memory(model, slip, slip_angle, h, z_u, k0, au, shear_origin)
        out["z_u_m"][i] = z_u
        out["sinkage_m"][i] = h
        out["increment_m"][i] = h - z_u
        z_u = max(z_u, h)
        out["rut_depth_m"][i] = rut_floor(model, z_u, slip, k0, au)
        out["Fx_N"][i] = f.Fx[0]
        out["Fy_N"][i] = f.Fy[0]
        out["Fz_N"][i] = f.Fz[0]
        out["T_Nm"][i] = f.T[0]
    return out
