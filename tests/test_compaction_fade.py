"""Rolling resistance needs the wheel centre to advance (rover_dyn.terramechanics.slip): the
rollouts' F_x is F_x(s) - g F_x(0), g = 1 - smoothstep(|v_x| / v_adv), and nothing else
changes. Checked against an independent quadrature (scipy) of eq. (11) at zero slip, against
the single-wheel law, for the sign of the force on a creeping wheel, and at the rover level
on the cells that failed without it (tests/test_robustness.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from rover_dyn.soil import WheelParameters, soil_preset
from rover_dyn.terramechanics.contact import N_OUT, OUT_FX, ContactModel, _one_wheel, wheel_forces, wheel_forces_array
from rover_dyn.terramechanics.slip import ADVANCE_FACTOR, V_EPS, _unadvanced_share, advance_faded, wheel_contact

WHEEL = WheelParameters(radius=0.09, width=0.06)
V_ADV = ADVANCE_FACTOR * V_EPS


def _kernel(model, s, beta, h, lat=-1.0):
    out = np.zeros((1, N_OUT))
    _one_wheel(model.params, s, beta, h, lat, model.nodes, model.weights, out, 0)
    return out[0]


def _free_rolling_pull(soil, wheel, h):
    """F_x at s = 0, beta = 0 of the seed law (eqs. 5-11, no effects: theta_r = 0,
    theta_m = a0 theta_f) by adaptive quadrature, independent of the kernel's Gauss rule:
    r b ∫ (tau_x cos - sigma sin) over [0, theta_f], tau_x = (c + sigma tan phi)(1 - e^(-j/K)),
    j = r [(theta_f - theta) - (sin theta_f - sin theta)]."""
    r, b, n = wheel.radius, wheel.width, soil.n
    K = (soil.k_c / b + soil.k_phi) * r**n
    th_f = math.acos(1.0 - h / r)
    th_m = soil.a0 * th_f
    cf, sf = math.cos(th_f), math.sin(th_f)

    def sigma(th):
        if th >= th_m:
            return K * max(math.cos(th) - cf, 0.0) ** n
        th_eq = th_f - th / th_m * (th_f - th_m)  # the rear mapping of eq. (6) with theta_r = 0
        return K * max(math.cos(th_eq) - cf, 0.0) ** n

    def integrand(th):
        sg = sigma(th)
        j = r * ((th_f - th) - (sf - math.sin(th)))
        tau = (soil.c + sg * math.tan(soil.phi)) * (1.0 - math.exp(-j / soil.k_x0))
        return tau * math.cos(th) - sg * math.sin(th)

    opts = dict(epsabs=0, epsrel=1e-11, limit=200)
    return r * b * (quad(integrand, 0.0, th_m, **opts)[0] + quad(integrand, th_m, th_f, **opts)[0])


@pytest.mark.parametrize("soil_name", ["Apollo_regolith_loose", "jfr2007", "FJS-1"])
def test_a_wheel_spinning_in_place_meets_no_rolling_resistance(soil_name):
    """v_x = 0, r omega = 0.18 m/s (s = 1): F_x is the law's at s = 1 less its free-rolling
    pull (a resistance, < 0); F_z and the torque are the law's."""
    soil = soil_preset(soil_name)
    model = ContactModel(soil, WHEEL, effects=frozenset())
    h = 0.02
    F, M, S, _ = wheel_contact(model, [0.0], [0.0], [2.0], [h])
    assert S[0] == 1.0
    law = wheel_forces(model, [1.0], [0.0], [h])
    free = _free_rolling_pull(soil, WHEEL, h)
    assert free < -0.5  # N: a real resistance is taken out
    assert F[0, 0] == pytest.approx(law.Fx[0] - free, rel=2e-3)
    assert F[0, 2] == pytest.approx(law.Fz[0], rel=1e-12)
    assert M[0, 1] == pytest.approx(-law.T[0], rel=1e-12)


def test_a_creeping_locked_wheel_is_resisted():
    """Locked (omega = 0) and creeping at 0.5-30 mm/s either way: the soil's F_x opposes the
    creep. (Taking out the compaction term alone left the rolling shear of the faded slip
    s ~ 0 pushing along the creep: rovers at rest on 10° slopes crept at mm/s.)"""
    for name in ("Apollo_regolith_dense", "Apollo_regolith_loose", "FJS-1", "jfr2007"):
        model = ContactModel(soil_preset(name), WHEEL)
        vx = np.concatenate([-np.geomspace(5e-4, 0.03, 60), np.geomspace(5e-4, 0.03, 60)])
        F, _, _, _ = wheel_contact(model, vx, np.zeros_like(vx), np.zeros_like(vx), np.full_like(vx, 0.02))
        assert np.all(F[:, 0] * np.sign(vx) < 0.0), name


def test_the_share_is_a_smoothstep_with_compact_support():
    assert _unadvanced_share(0.0, V_ADV) == 1.0
    assert _unadvanced_share(V_ADV, V_ADV) == 0.0 and _unadvanced_share(-2 * V_ADV, V_ADV) == 0.0
    assert _unadvanced_share(0.5 * V_ADV, V_ADV) == pytest.approx(0.5, abs=1e-15)
    v = np.linspace(-1.5 * V_ADV, 1.5 * V_ADV, 3001)
    g = np.array([_unadvanced_share(x, V_ADV) for x in v])
    assert np.all(np.abs(np.diff(g)) <= 1.5 / V_ADV * (v[1] - v[0]) * (1 + 1e-9))  # max slope 1.5 / v_adv


def test_from_the_advance_speed_on_the_law_is_exactly_the_published_one():
    """|v_x| >= v_adv: the rollouts' wrench is the law's, bit for bit."""
    model = ContactModel(soil_preset("GRC-1"), WHEEL)
    h = 0.018
    for vx in (V_ADV, 1.0001 * V_ADV, 0.05, -0.03):
        # s = 0.95: r omega = 20 v_x >= 40 mm/s clears the standstill blend (w = 1 - exp(-64))
        omega = 20.0 * vx / WHEEL.radius
        F, M, S, B = wheel_contact(model, [vx], [0.004], [omega], [h])
        d = 1.0 if vx > 0 else -1.0
        ref = _kernel(model, S[0], B[0], h, 0.004 / abs(omega * WHEEL.radius))
        assert F[0, 0] == d * ref[OUT_FX]


def test_wrench_is_continuous_through_the_fade():
    """A sweep of v_x across 0 and +-v_adv (spinning and locked wheel): no jump beyond what the
    fade's slope (1.5 |F_x(0)| / v_adv) and the law's own slope allow over the sweep step."""
    soil = soil_preset("Apollo_regolith_loose")
    model = ContactModel(soil, WHEEL)
    vx = np.linspace(-1.5 * V_ADV, 1.5 * V_ADV, 6001)
    dv = vx[1] - vx[0]
    free = abs(float(wheel_forces(model, [0.0], [0.0], [0.02]).Fx[0]))
    for omega in (2.0, 0.0):
        F, M, _, _ = wheel_contact(model, vx, np.zeros_like(vx), np.full_like(vx, omega), np.full_like(vx, 0.02))
        for c in range(3):
            jump = np.abs(np.diff(F[:, c]))
            assert jump.max() < 1.5 * free / V_ADV * dv + 5000.0 * dv, (omega, c, jump.max())


@pytest.mark.parametrize("vx", [0.0, 0.4e-3, 1.3e-3, 1.9e-3, 2.5e-3])
def test_single_wheel_predictions_fade_as_the_rollouts_do(vx):
    """slip.advance_faded on the quasi-static law's forces at a centre speed v_x is the
    rollouts' F_x at that speed (rim speed 60 mm/s, so the standstill blend is exactly 1;
    sliding sideways at 10 mm/s, the lateral ratio from the velocities), to rounding; F_y,
    F_z and T unchanged. (With r omega and v_x of opposite signs the rollouts blend the two
    frames of travel, which a measured row's (s, beta) does not carry.)"""
    model = ContactModel(soil_preset("cmu-sand"), WHEEL)
    h, vy, rw = 0.03, 0.01, 0.06
    F, M, S, B = wheel_contact(model, [vx], [vy], [rw / WHEEL.radius], [h])
    lat = abs(vy) / max(rw, abs(vx))
    f = wheel_forces_array(model, S[:1], B[:1], [h], lateral_ratio=[lat])
    plain = f.copy()
    advance_faded(model, f, B[:1], [h], [vx], lateral_ratio=[lat])
    assert F[0, 0] == pytest.approx(f[0, OUT_FX], rel=1e-12, abs=1e-12)
    assert np.array_equal(f[:, 1:], plain[:, 1:])
    if abs(vx) >= V_ADV:
        assert f[0, OUT_FX] == plain[0, OUT_FX]  # advancing: the published law bit for bit
    else:
        assert f[0, OUT_FX] != plain[0, OUT_FX]  # the zero-slip pull is (partly) out


def test_datasets_carry_the_advance_speed_and_refuse_a_bad_one(tmp_path, shared_data):
    """CMU rows: |v_x| = V |cos beta| from carriage_speed_m_s (0 at beta = 90°); a NaN or
    negative carriage speed names the column and the row."""
    from rover_dyn.discrepancy.data import prepare
    from rover_dyn.errors import DataError
    from rover_dyn.wheel_data import load_wheel_data

    path = shared_data / "cmu_3dterra_smooth.csv"
    raw = load_wheel_data(path)
    ds = prepare(raw, soil="cmu-sand", wheel_radius=0.058, wheel_width=0.05, slip_definition="total-travel")
    V = raw.numeric["carriage_speed_m_s"]
    assert np.allclose(ds.advance_speed, V * np.abs(np.cos(raw.slip_angle)), rtol=0, atol=1e-15)
    side = np.abs(np.degrees(raw.slip_angle)) > 89.0
    assert side.any() and np.all(ds.advance_speed[side] < 0.01 * V[side])
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    col = head.index("carriage_speed_m_s")
    for bad in ("nan", "-0.01"):
        rows = [lines[0]] + lines[1:4]
        cells = rows[2].split(",")
        cells[col] = bad
        rows[2] = ",".join(cells)
        p = tmp_path / f"bad_{bad}.csv"
        p.write_text("\n".join(rows) + "\n")
        with pytest.raises(DataError, match="carriage_speed_m_s.*row 2"):
            prepare(load_wheel_data(p), soil="cmu-sand", wheel_radius=0.058, wheel_width=0.05)


def test_cmu_predictions_change_only_where_the_wheel_does_not_advance(shared_data):
    """The calibration's predictions of the CMU smooth rows (catalogue soil): the rows at
    beta = 90° (v_x = 0) lose the rolling resistance, every other row (v_x >= 2.6 mm/s) is the
    published law bit for bit."""
    from rover_dyn.discrepancy.calibrate import ModelSpec, Predictor
    from rover_dyn.discrepancy.data import prepare
    from rover_dyn.wheel_data import load_wheel_data

    raw = load_wheel_data(shared_data / "cmu_3dterra_smooth.csv")
    ds = prepare(raw, soil="cmu-sand", wheel_radius=0.058, wheel_width=0.05, slip_definition="total-travel")
    spec = ModelSpec(effects=frozenset(), params=())
    faded, _ = Predictor(ds).predict(spec, np.zeros(0))
    ds.advance_speed = None
    plain, _ = Predictor(ds).predict(spec, np.zeros(0))
    side = np.abs(np.degrees(ds.beta)) > 89.0
    assert np.array_equal(faded["Fx_N"][~side], plain["Fx_N"][~side])
    assert np.all(faded["Fx_N"][side] > plain["Fx_N"][side])
    for c in ("Fy_N", "sinkage_m"):
        assert np.array_equal(faded[c], plain[c])
