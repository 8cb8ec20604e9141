"""Single-wheel data prepared for the discrepancy workflow: inputs, channels, per-row soil
and wheel groups, noise per channel, and the grouped split into held-out conditions and
cross-validation folds.

Choices made explicit:

* **Channels.** ``Fx_N``, ``Fy_N``, ``T_Nm`` and ``sinkage_m`` are predicted by the model at
  the quasi-static sinkage for the row's load (the sinkage channel *is* that sinkage).
  ``Fz_N`` is dropped when it equals ``load_N`` (a free vertical axis: it carries no
  information once the sinkage balances the load); otherwise it is dropped too, with a
  note, because the quasi-static model predicts F_z = W by construction.
* **Slip definition.** ``heading`` (our eq. 3, slip along the wheel heading) or
  ``total-travel`` (the CMU test bed: s = (r omega - V) / max(V, r omega) with V the
  *total* travel speed). Total-travel slip is converted to heading slip through the
  kinematics: r omega from s and V, v_x = V cos beta, then eq. (3) with the standstill
  regularisation of :func:`rover_dyn.terramechanics.slip_state`.
* **Noise.** Per-row ``*_std_*`` columns (divided by sqrt(n_trials) when that column
  exists: the value is a mean over trials) when present, shrunk halfway to the channel's
  pooled value (a std from 3 trials is itself very noisy); otherwise a difference-based
  estimate (Gasser–Sargent–Steinberg pseudo-residuals along slip within each series of
  equal slip angle, load and wheel), robust (1.4826 MAD); the method is reported.
* **Conditions.** Rows with equal (slip, slip angle, load, soil, wheel) are one test
  condition (replicates); a condition is never split between train and test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError, ParameterError, UnknownNameError
from ..soil import SoilParameters, WheelParameters, soil_preset
from ..terramechanics import slip_state
from ..wheel_data import WheelData

#: Channels the workflow can predict, with their unit (for reports).
CHANNEL_UNITS = {"Fx_N": "N", "Fy_N": "N", "T_Nm": "N m", "sinkage_m": "m"}
SLIP_DEFINITIONS = ("heading", "total-travel")
#: 1.4826 MAD is the standard deviation of Gaussian noise (a robust scale).
MAD_TO_STD = 1.4826
#: Without replicates, std columns or enough difference triples the noise is assumed to be
#: this fraction of the channel's range ...
ASSUMED_NOISE_FRACTION_OF_RANGE = 0.03
#: ... and no noise estimate is below this fraction of the channel's largest magnitude.
NOISE_FLOOR_FRACTION = 1e-3


@dataclass
class Group:
    """Rows sharing one soil and one wheel (per-row geometry gives several groups)."""

    soil: SoilParameters
    wheel: WheelParameters
    rows: np.ndarray  # indices into the dataset


@dataclass
class Dataset:
    """Inputs and measured channels, ready for fitting.

    Attributes:
        slip: (N,) heading slip ratio s in [-1, 1] (eq. 3).
        beta: (N,) slip angle [rad].
        load: (N,) vertical load W [N].
        y: channel -> (N,) measured values (NaN: not measured in that row).
        sigma_row: channel -> (N,) noise std used to weight each row [channel unit].
        noise: channel -> pooled noise std [channel unit].
        noise_method: channel -> how it was obtained (plain words).
        groups: soil/wheel groups.
        condition: (N,) integer id of the test condition.
        series: (N,) integer id of the (slip angle, load, soil/wheel) series along slip.
        notes: plain-words remarks on the preparation.
        lateral_ratio: (N,) |v_y| / max(r omega, |v_x|) where the velocities are known
            (total-travel data), passed to the contact law as the rollouts do
            (:mod:`rover_dyn.terramechanics.slip`); None: the law takes (1 - s) tan(beta).
        advance_speed: (N,) |v_x| = V |cos beta| [m/s], the wheel centre's speed along its
            heading, where the file gives the travel speed V (column ``carriage_speed_m_s``):
            below a few mm/s the rollouts fade the rolling resistance
            (:func:`rover_dyn.terramechanics.slip.advance_faded`) and so do the predictions
            (the CMU wheel at beta = 90°); None: every row advances.
    """

    slip: np.ndarray
    beta: np.ndarray
    load: np.ndarray
    y: dict
    sigma_row: dict
    noise: dict
    noise_method: dict
    groups: list
    condition: np.ndarray
    series: np.ndarray = None
    notes: list = field(default_factory=list)
    source: str = ""
    lateral_ratio: np.ndarray = None
    advance_speed: np.ndarray = None

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.y)

    def __len__(self) -> int:
        return int(self.slip.shape[0])


def _convert_total_travel_slip(s_total, beta, radius=1.0):
    """Heading slip (eq. 3) from the CMU definition s = (r w - V)/max(V, r w), V total speed."""
    V = 1.0
    rw = np.where(s_total >= 0.0, V / np.maximum(1.0 - s_total, 1e-9), V * (1.0 + s_total))
    v_x = V * np.cos(beta)
    v_y = V * np.sin(beta)
    _, s, _, _ = slip_state(radius, v_x, v_y, rw / radius, 1e-9)
    return np.clip(np.asarray(s, dtype=float), -1.0, 1.0)


def _row_soil(raw: WheelData, i, soil_name, soil_override):
    if soil_override is not None:
        return soil_override
    name = soil_name if soil_name else (raw.text.get("soil_simulant") or [None] * len(raw))[i]
    if name is None:
        raise DataError(f"{raw.path}: no soil given (--soil) and no 'soil_simulant' column")
    try:
        soil = soil_preset(name)
    except UnknownNameError as exc:
        raise DataError(f"{raw.path}: column 'soil_simulant', row {raw.row_number(i)}: {exc}") from None
    K = raw.numeric.get("soil_shear_modulus_K_m")
    if K is not None and not soil_name:
        if not (np.isfinite(K[i]) and K[i] > 0):
            raise DataError(
                f"{raw.path}: column 'soil_shear_modulus_K_m', row {raw.row_number(i)}: {K[i]} must be > 0 [m]"
            )
        soil = soil.replace(k_x0=float(K[i]), k_y0=float(K[i]), k_x1=0.0, k_y1=0.0)
    return soil


def _row_wheel(raw: WheelData, i, radius, width):
    def col(name):
        v = raw.numeric.get(name)
        return None if v is None else float(v[i])

    r = radius if radius is not None else col("wheel_radius_m")
    b = width if width is not None else col("wheel_width_m")
    if r is None or b is None:
        missing = "wheel_radius_m" if r is None else "wheel_width_m"
        raise DataError(f"{raw.path}: no wheel geometry: give --wheel-radius-m/--wheel-width-m or a {missing!r} column")
    hg = col("grouser_height_m") if radius is None else None
    count = col("grouser_count") if radius is None else None
    try:
        return WheelParameters(radius=r, width=b, grouser_height=hg or 0.0, grouser_count=int(count or 0), name="data")
    except ParameterError as exc:
        raise DataError(f"{raw.path}: row {raw.row_number(i)}: wheel geometry: {exc}") from None


def _gss_noise(x, y, series):
    """Robust difference-based noise std along x within each series (None if < 6 triples)."""
    vals = []
    for g in np.unique(series):
        idx = np.flatnonzero((series == g) & np.isfinite(y))
        idx = idx[np.argsort(x[idx], kind="stable")]
        xs, ys = x[idx], y[idx]
        for k in range(1, len(idx) - 1):
            d = xs[k + 1] - xs[k - 1]
            if d <= 0:
                continue
            a = (xs[k + 1] - xs[k]) / d
            b = 1.0 - a
            e = a * ys[k - 1] + b * ys[k + 1] - ys[k]
            vals.append(e / math.sqrt(a * a + b * b + 1.0))
    if len(vals) < 6:
        return None, len(vals)
    vals = np.asarray(vals)
    return float(MAD_TO_STD * np.median(np.abs(vals - np.median(vals)))), len(vals)


def prepare(
    raw: WheelData, *, soil=None, wheel_radius=None, wheel_width=None, slip_definition="heading", channels=None
) -> Dataset:
    """Build a :class:`Dataset` from loaded measurements.

    Args:
        raw: from :func:`rover_dyn.wheel_data.load_wheel_data`.
        soil: a preset name, a :class:`SoilParameters`, or None to use the per-row
            ``soil_simulant`` column (with ``soil_shear_modulus_K_m`` as k_x0 = k_y0).
        wheel_radius, wheel_width: [m]; None to use the per-row ``wheel_radius_m`` /
            ``wheel_width_m`` columns (and then ``grouser_height_m``).
        slip_definition: ``heading`` or ``total-travel`` (see the module docstring).
        channels: restrict to these channels (default: every predictable one present).
    """
    if slip_definition not in SLIP_DEFINITIONS:
        raise ParameterError("slip_definition", slip_definition, " or ".join(SLIP_DEFINITIONS))
    n = len(raw)
    notes = []
    soil_obj = soil if isinstance(soil, SoilParameters) else None
    soil_name = soil if isinstance(soil, str) else None
    if soil_name:
        soil_preset(soil_name)  # raises UnknownNameError listing the presets
    beta = np.asarray(raw.slip_angle, dtype=float)
    slip = np.asarray(raw.slip, dtype=float)
    lateral = None
    if slip_definition == "total-travel":
        s_total = slip
        slip = _convert_total_travel_slip(s_total, beta)
        notes.append("slip converted from the total-travel definition to heading slip (eq. 3)")
        # |v_y| / max(r omega, |v_x|) as the rollouts' slip state (terramechanics.slip), passed
        # to the law: (s, beta) lose it where v_x = 0 (beta = 90°). Velocities in units of the
        # travel speed V: v_y = sin(beta), v_x = cos(beta). Braking (|v_x| > r omega) divides by
        # |v_x| (the soil passes under the patch at the centre's speed), as slip.py does; it
        # divided by r omega before, a lateral ratio up to 1/(1 + s) times too large on skid rows.
        rw = np.where(s_total >= 0.0, 1.0 / np.maximum(1.0 - s_total, 1e-9), 1.0 + s_total)
        denom = np.maximum(np.maximum(rw, np.abs(np.cos(beta))), 1e-12)
        lateral = np.minimum(np.abs(np.sin(beta)) / denom, 1e12)
    V = raw.numeric.get("carriage_speed_m_s")
    if V is not None:
        bad = ~(np.isfinite(V) & (V >= 0.0))
        if bad.any():
            k = int(np.argmax(bad))
            raise DataError(
                f"{raw.path}: column 'carriage_speed_m_s', row {raw.row_number(k)}: {V[k]} must be a finite speed >= 0 [m/s]"
            )
    advance = raw.advance_speed()
    # groups of equal soil and wheel
    keys, groups = {}, []
    for i in range(n):
        s_i = _row_soil(raw, i, soil_name, soil_obj)
        w_i = _row_wheel(raw, i, wheel_radius, wheel_width)
        key = (s_i, w_i)
        if key not in keys:
            keys[key] = len(groups)
            groups.append([s_i, w_i, []])
        groups[keys[key]][2].append(i)
    groups = [Group(s, w, np.asarray(r, dtype=int)) for s, w, r in groups]
    group_of = np.empty(n, dtype=int)
    for gi, g in enumerate(groups):
        group_of[g.rows] = gi
    # channels
    y, sig_in = {}, {}
    for c, v in raw.channels.items():
        if c == "Fz_N":
            same = np.allclose(v, raw.load, rtol=1e-9, atol=1e-9, equal_nan=False)
            notes.append(
                "Fz_N dropped: "
                + (
                    "identical to load_N (free vertical axis), no information under quasi-static sinkage"
                    if same
                    else "the quasi-static model predicts F_z = W by construction"
                )
            )
            continue
        if channels is not None and c not in channels:
            continue
        fin = np.isfinite(v)
        vals = v[fin]
        if vals.size >= 1 and np.ptp(vals) == 0.0:
            rows = np.flatnonzero(fin) + 1
            raise DataError(
                f"{raw.path}: column {c!r}, rows {rows[0]}-{rows[-1]}: every value equals {float(vals[0])!r} "
                "(no variation: nothing to fit)"
            )
        if vals.size < 3:
            notes.append(f"{c} dropped: fewer than 3 values")
            continue
        y[c] = np.asarray(v, dtype=float)
        if c in raw.std:
            sig_in[c] = np.asarray(raw.std[c], dtype=float)
    if channels is not None:
        for c in channels:
            if c not in y:
                raise DataError(
                    f"{raw.path}: channel {c!r} requested but not usable (columns: {', '.join(raw.channels)})"
                )
    if not y:
        raise DataError(f"{raw.path}: no usable channel; need one of {', '.join(CHANNEL_UNITS)}")
    # conditions: equal inputs within a group
    cond_key = {}
    condition = np.empty(n, dtype=int)
    for i in range(n):
        k = (group_of[i], round(float(slip[i]), 4), round(float(np.degrees(beta[i])), 2), round(float(raw.load[i]), 2))
        condition[i] = cond_key.setdefault(k, len(cond_key))
    # series along slip for the difference-based noise
    series_key = {}
    series = np.empty(n, dtype=int)
    for i in range(n):
        k = (group_of[i], round(float(np.degrees(beta[i])), 2), round(float(raw.load[i]), 1))
        series[i] = series_key.setdefault(k, len(series_key))
    n_trials = raw.numeric.get("n_trials")
    noise, sigma_row, method = {}, {}, {}
    for c, v in y.items():
        if c in sig_in and np.isfinite(sig_in[c][np.isfinite(v)]).all():
            s_row = sig_in[c].copy()
            txt = f"from the per-row {c.split('_')[0]}_std column"
            if n_trials is not None and np.all(n_trials >= 1):
                s_row = s_row / np.sqrt(n_trials)
                txt += " / sqrt(n_trials) (the value is a mean over trials)"
            pooled = float(np.sqrt(np.nanmean(s_row[np.isfinite(v)] ** 2)))
            if not pooled > 0:
                raise DataError(f"{raw.path}: column {c.split('_')[0]}_std: all zero")
            sigma_row[c] = np.sqrt(0.5 * s_row**2 + 0.5 * pooled**2)
            noise[c] = pooled
            method[c] = txt + ", shrunk halfway to the pooled value"
        else:
            est, m = _gss_noise(slip, v, series)
            if est is None or not est > 0:
                rng = float(np.nanmax(v) - np.nanmin(v))
                est = ASSUMED_NOISE_FRACTION_OF_RANGE * rng
                method[c] = (
                    f"assumed 3% of the channel's range: only {m} difference triples along slip "
                    "(no replicates, no std column)"
                )
            else:
                method[c] = (
                    f"difference-based estimate (Gasser-Sargent-Steinberg pseudo-residuals along slip, "
                    f"{m} triples, robust MAD); no replicates or std column"
                )
            floor = NOISE_FLOOR_FRACTION * float(np.nanmax(np.abs(v)))
            est = max(est, floor)
            noise[c] = est
            sigma_row[c] = np.full(n, est)
    return Dataset(
        slip,
        beta,
        np.asarray(raw.load, dtype=float),
        y,
        sigma_row,
        noise,
        method,
        groups,
        condition,
        series,
        notes,
        raw.path,
        lateral,
        advance,
    )


def split_conditions(ds: Dataset, holdout_fraction=0.25, n_folds=5, seed=0):
    """Held-out rows and CV fold ids of the remaining rows, grouped by condition.

    Conditions are ordered by (slip-angle level, load tercile, slip) and taken
    systematically (every 1/fraction-th, random offset) so the held-out set is
    stratified by slip angle and load and spread over slip. Folds: the same
    systematic assignment on the training conditions.

    Returns ``(train_rows, test_rows, fold_of_row)`` with ``fold_of_row[i]`` the fold
    of training row ``i`` (-1 for held-out rows).
    """
    rng = np.random.default_rng(seed)
    conds = np.unique(ds.condition)
    first = np.array([np.flatnonzero(ds.condition == c)[0] for c in conds])
    beta_deg = np.round(np.degrees(np.abs(ds.beta[first])), 1)
    load = ds.load[first]
    if np.unique(np.round(load, 1)).size <= 4:
        load_bin = np.round(load, 1)
    else:
        load_bin = np.digitize(load, np.quantile(load, [1 / 3, 2 / 3]))
    order = np.lexsort((ds.slip[first], load_bin, beta_deg))
    n_c = conds.size
    test_mask = np.zeros(n_c, dtype=bool)
    if holdout_fraction > 0:
        step = max(2, int(round(1.0 / holdout_fraction)))
        off = int(rng.integers(step))
        test_mask[order[off::step]] = True
    train_order = [k for k in order if not test_mask[k]]
    n_folds = int(max(2, min(n_folds, len(train_order))))
    fold_c = np.full(n_c, -1)
    off = int(rng.integers(n_folds))
    for j, k in enumerate(train_order):
        fold_c[k] = (j + off) % n_folds
    cond_index = {c: k for k, c in enumerate(conds)}
    fold_row = np.array([fold_c[cond_index[c]] for c in ds.condition])
    test_row = np.array([test_mask[cond_index[c]] for c in ds.condition])
    return np.flatnonzero(~test_row), np.flatnonzero(test_row), fold_row


# ------------------------------------------------------------------ rover logs: unit checks
#: Fastest plausible planetary-rover speed [m/s]: the Apollo LRV's top speed was ~3.6 m/s
#: (13 km/h, the fastest vehicle driven on another body); Curiosity drives at ~0.04 m/s.
MAX_PLAUSIBLE_SPEED_M_S = 5.0
#: Fastest plausible sustained yaw rate [rad/s] (115 deg/s; a small rover turning on a
#: 0.5 m radius at 0.45 m/s yaws at 0.9 rad/s).
MAX_PLAUSIBLE_YAW_RATE_RAD_S = 2.0
#: Rates are measured over windows of at least this long [s] (so that pose noise at a
#: high sampling rate does not read as speed).
RATE_WINDOW_S = 1.0
#: The travel-direction check uses windows that move at least this far [m].
MIN_TRAVEL_M = 0.05
#: ... and calls yaw "degrees" when, read as radians, it is off the travel direction by more
#: than this (median, modulo reversing) while read as degrees it is within half of that.
HEADING_MISMATCH_RAD = math.radians(20.0)


def _windows(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j): j the first sample at least RATE_WINDOW_S after i (the whole log
    when it is shorter)."""
    if t[-1] - t[0] < RATE_WINDOW_S:
        return np.array([0]), np.array([t.size - 1])
    j = np.searchsorted(t, t + RATE_WINDOW_S)
    i = np.flatnonzero(j < t.size)
    return i, j[i]


def _fold(a):
    """Angle difference folded to [0, pi/2] (a heading and its reverse are one axis)."""
    a = np.abs((np.asarray(a) + math.pi / 2) % math.pi - math.pi / 2)
    return a


def check_log_units(t, pose, path: str = "") -> None:
    """Raise :class:`DataError` when a rover log's numbers are implausible in SI units,
    naming the value and the likely mistake:

    * a speed over :data:`RATE_WINDOW_S` windows above :data:`MAX_PLAUSIBLE_SPEED_M_S`
      (positions in millimetres or centimetres?);
    * a yaw rate above :data:`MAX_PLAUSIBLE_YAW_RATE_RAD_S`, a first yaw beyond one turn
      (2 pi), or a yaw that, read in degrees, follows the direction of travel far better
      than read in radians (yaw in degrees?).

    ``t`` (N,) [s], ``pose`` (N, 3): x [m], y [m], yaw [rad]."""
    t = np.asarray(t, dtype=float)
    pose = np.asarray(pose, dtype=float)
    where = f"{path}: " if path else ""
    i, j = _windows(t)
    dt = t[j] - t[i]
    step = np.hypot(pose[j, 0] - pose[i, 0], pose[j, 1] - pose[i, 1])
    speed = step / dt
    k = int(np.argmax(speed))
    v = float(speed[k])
    if v > MAX_PLAUSIBLE_SPEED_M_S:
        raise DataError(
            f"{where}columns 'x_m', 'y_m', rows {i[k] + 1}-{j[k] + 1}: the rover moves at {v:.4g} m/s "
            f"(t = {t[i[k]]:g} to {t[j[k]]:g} s), beyond {MAX_PLAUSIBLE_SPEED_M_S:g} m/s for a planetary rover; "
            f"positions in millimetres or centimetres? (/1000: {v / 1000:.3g} m/s, /100: {v / 100:.3g} m/s); "
            "give x_m, y_m in metres"
        )
    yaw = pose[:, 2]
    if abs(yaw[0]) > 2 * math.pi:
        raise DataError(
            f"{where}column 'yaw_rad', row 1: {yaw[0]:g} rad is beyond one turn (2 pi) at the start; "
            f"yaw in degrees? ({yaw[0]:g} deg = {math.radians(yaw[0]):.4g} rad); give yaw_rad in radians"
        )
    rate = np.abs(np.unwrap(yaw)[j] - np.unwrap(yaw)[i]) / dt
    k = int(np.argmax(rate))
    if rate[k] > MAX_PLAUSIBLE_YAW_RATE_RAD_S:
        raise DataError(
            f"{where}column 'yaw_rad', rows {i[k] + 1}-{j[k] + 1}: the rover yaws at {rate[k]:.4g} rad/s, beyond "
            f"{MAX_PLAUSIBLE_YAW_RATE_RAD_S:g} rad/s; yaw in degrees? ({rate[k]:.4g} deg/s = "
            f"{math.radians(rate[k]):.3g} rad/s); give yaw_rad in radians"
        )
    moving = step > MIN_TRAVEL_M
    if np.count_nonzero(moving) >= 3:
        heading = np.arctan2(pose[j, 1] - pose[i, 1], pose[j, 0] - pose[i, 0])[moving]
        mid = 0.5 * (yaw[i] + yaw[j])[moving]
        as_rad = float(np.median(_fold(heading - mid)))
        as_deg = float(np.median(_fold(heading - np.radians(mid))))
        if as_rad > HEADING_MISMATCH_RAD and as_deg < 0.5 * as_rad:
            raise DataError(
                f"{where}column 'yaw_rad': read in radians the heading is {math.degrees(as_rad):.0f} deg off the "
                f"direction of travel (median), read in degrees {math.degrees(as_deg):.0f} deg; yaw in degrees? "
                "give yaw_rad in radians"
            )
