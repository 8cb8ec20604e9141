"""The fitted parameters of the workflow: soil *nuisance* parameters and each library
effect's parameters, in the internal coordinates the optimiser sees.

Nuisance parameters are log-multipliers u on the preset values, shared by every
soil/wheel group of the data (one data set, one set of corrections):

| name      | acts on                         | value              | bounds of the multiplier |
|-----------|---------------------------------|--------------------|--------------------------|
| c         | cohesion c [Pa]                 | c0 exp(u)          | 0.1 – 10 |
| phi       | friction angle [rad]            | phi0 exp(u)        | 0.3 – 1.5 (phi < 80°; low values = a smooth rim sliding on the soil) |
| k_soil    | k_c and k_phi together          | k0 exp(u)          | 0.05 – 20 |
| n         | sinkage exponent                | n0 exp(u)          | 0.5 – 2 (n <= 2.5) |
| k_shear   | k_x0, k_y0 (and slopes) [m]     | k0 exp(u)          | 0.2 – 5 |

k_c and k_phi are merged: with one wheel width only K = (k_c/b + k_phi) r^n is
identifiable (eq. 7). A preset with c = 0 uses 100 Pa as the reference value.
Optional: ``sinkage_offset`` [m], an additive datum offset of the measured sinkage.

Effect parameters are linear, with the effect's null value at 0 so that x = 0 is exactly
the model without the effect:

| effect            | internal parameter(s)                       | null | maps to |
|-------------------|---------------------------------------------|------|---------|
| bulldozing        | bulldozing_scale in [0, 5]                  | 0 | soil.bulldozing_scale |
| rear_contact      | lam in [0, 1]                               | 0 | soil.lam |
| stress_peak_shift | a1 in [-a, a], a = min(a0, 1 - a0, 0.4)     | 0 | soil.a1 |
| shear_anisotropy  | log(k_y0/k_x0), k_x1/k_x0, k_y1/k_y0 [1/rad] | 0, 0, 0 | soil.k_y0, k_x1, k_y1 (always positive) |
| slip_sinkage      | n1/n in [-0.9, 0.9]                         | 0 | soil.n1 = (n1/n) n (keeps 0 < n(s) <= 5) |
| grouser           | lambda_s in [0, 1] when the data give the lug height, else h_g in [0, min(0.03, r/2)] m | 0 | wheel.grouser_shear_factor / grouser_height |

The relative forms keep every fitted combination valid while the nuisance parameters
move; reports convert back to the registry's own fields.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..terramechanics.effects import EFFECTS


@dataclass(frozen=True)
class FitParameter:
    """One coordinate of the optimiser.

    Attributes:
        name: unique name ("c", "bulldozing.bulldozing_scale", ...).
        effect: the effect it belongs to (None: nuisance).
        lower, upper: bounds in internal coordinates.
        null: the value at which the effect is absent (nuisance: 0 = the preset).
        typical: a typical value when present (start point, signature step).
        unit: unit of the internal coordinate (for reports).
    """

    name: str
    effect: str | None
    lower: float
    upper: float
    null: float
    typical: float
    unit: str = "-"


def nuisance_parameters(groups, with_sinkage_offset=False) -> list[FitParameter]:
    """Log-multipliers on the preset soil values (see the module table)."""
    phi_max = max(g.soil.phi for g in groups)
    n_max = max(g.soil.n for g in groups)
    out = [
        FitParameter("c", None, math.log(0.1), math.log(10.0), 0.0, 0.0, "log"),
        FitParameter("phi", None, math.log(0.3), min(math.log(1.5), math.log(math.radians(80.0) / phi_max)), 0.0, 0.0, "log"),
        FitParameter("k_soil", None, math.log(0.05), math.log(20.0), 0.0, 0.0, "log"),
        FitParameter("n", None, math.log(0.5), min(math.log(2.0), math.log(2.5 / n_max)), 0.0, 0.0, "log"),
        FitParameter("k_shear", None, math.log(0.2), math.log(5.0), 0.0, 0.0, "log"),
    ]
    if with_sinkage_offset:
        out.append(FitParameter("sinkage_offset", None, -0.02, 0.02, 0.0, 0.0, "m"))
    return out


def effect_parameters(effect: str, groups) -> list[FitParameter]:
    """The internal parameters of one library effect for these soil/wheel groups."""
    e = EFFECTS[effect]
    if effect == "bulldozing":
        return [FitParameter("bulldozing.bulldozing_scale", effect, 0.0, e.bounds[0][1], 0.0, e.typical[0])]
    if effect == "rear_contact":
        return [FitParameter("rear_contact.lam", effect, 0.0, 1.0, 0.0, e.typical[0])]
    if effect == "stress_peak_shift":
        a = min(min(g.soil.a0, 1.0 - g.soil.a0) for g in groups)
        a = 0.999 * min(a, e.bounds[0][1], -e.bounds[0][0])
        return [FitParameter("stress_peak_shift.a1", effect, -a, a, 0.0, min(e.typical[0], 0.5 * a))]
    if effect == "shear_anisotropy":
        # registry typical (k_y0 - k_x0, k_x1, k_y1) = (-0.023, 0.043, 0.020) for k_x0 = 0.036 m
        kx0 = 0.036
        ky0 = kx0 + e.typical[0]
        return [FitParameter("shear_anisotropy.log_ky0_over_kx0", effect, -2.3, 2.3, 0.0, math.log(ky0 / kx0)),
                FitParameter("shear_anisotropy.kx1_over_kx0", effect, -0.6, 5.0, 0.0, e.typical[1] / kx0, "1/rad"),
                FitParameter("shear_anisotropy.ky1_over_ky0", effect, -0.6, 5.0, 0.0, e.typical[2] / ky0, "1/rad")]
    if effect == "slip_sinkage":
        return [FitParameter("slip_sinkage.n1_over_n", effect, -0.9, 0.9, 0.0, e.typical[0])]
    if effect == "grouser":
        if any(g.wheel.grouser_height > 0 for g in groups):
            return [FitParameter("grouser.grouser_shear_factor", effect, 0.0, 1.0, 0.0, 1.0)]
        r_min = min(g.wheel.radius for g in groups)
        return [FitParameter("grouser.grouser_height", effect, 0.0, min(e.bounds[0][1], 0.5 * r_min), 0.0,
                             e.typical[0], "m")]
    raise KeyError(effect)


def apply(groups, params, x, effects):
    """(soil, wheel) per group for internal coordinates ``x`` of ``params``.

    Effects in ``effects`` but without fitted parameters (the baseline's) keep the
    preset's values.
    """
    v = {p.name: float(xi) for p, xi in zip(params, x)}
    out = []
    for g in groups:
        s, w = g.soil, g.wheel
        ch = {}
        if "c" in v:
            ch["c"] = (s.c if s.c > 0 else 100.0) * math.exp(v["c"])
        if "phi" in v:
            ch["phi"] = s.phi * math.exp(v["phi"])
        if "k_soil" in v:
            f = math.exp(v["k_soil"])
            ch["k_c"], ch["k_phi"] = s.k_c * f, s.k_phi * f
        n = s.n * math.exp(v.get("n", 0.0))
        ch["n"] = n
        fk = math.exp(v.get("k_shear", 0.0))
        kx0 = s.k_x0 * fk
        ch["k_x0"], ch["k_y0"], ch["k_x1"], ch["k_y1"] = kx0, s.k_y0 * fk, s.k_x1 * fk, s.k_y1 * fk
        if "shear_anisotropy.log_ky0_over_kx0" in v:
            ky0 = kx0 * math.exp(v["shear_anisotropy.log_ky0_over_kx0"])
            ch["k_y0"] = ky0
            ch["k_x1"] = kx0 * v["shear_anisotropy.kx1_over_kx0"]
            ch["k_y1"] = ky0 * v["shear_anisotropy.ky1_over_ky0"]
        if "bulldozing.bulldozing_scale" in v:
            ch["bulldozing_scale"] = v["bulldozing.bulldozing_scale"]
        if "rear_contact.lam" in v:
            ch["lam"] = v["rear_contact.lam"]
        if "stress_peak_shift.a1" in v:
            ch["a1"] = v["stress_peak_shift.a1"]
        if "slip_sinkage.n1_over_n" in v:
            ch["n1"] = v["slip_sinkage.n1_over_n"] * n
        elif abs(s.n1) >= n:  # keep a preset n1 valid while n moves
            ch["n1"] = math.copysign(0.9 * n, s.n1)
        if "grouser.grouser_shear_factor" in v:
            w = w.replace(grouser_shear_factor=v["grouser.grouser_shear_factor"])
        elif "grouser.grouser_height" in v:
            w = w.replace(grouser_height=v["grouser.grouser_height"], grouser_shear_factor=1.0)
        if "stress_peak_shift" not in effects and abs(s.a1) > min(s.a0, 1 - s.a0):
            ch["a1"] = 0.0
        out.append((s.replace(**ch), w))
    return out


def registry_values(groups, params, x) -> dict:
    """The fitted effect parameters in the registry's own fields (first group's soil)."""
    pairs = apply(groups[:1], params, x, frozenset())
    soil, wheel = pairs[0]
    v = {p.name: float(xi) for p, xi in zip(params, x)}
    out = {}
    if "bulldozing.bulldozing_scale" in v:
        out["bulldozing_scale"] = soil.bulldozing_scale
    if "rear_contact.lam" in v:
        out["lam"] = soil.lam
    if "stress_peak_shift.a1" in v:
        out["a1"] = soil.a1
    if "shear_anisotropy.log_ky0_over_kx0" in v:
        out.update(k_y0_minus_k_x0=soil.k_y0 - soil.k_x0, k_x1=soil.k_x1, k_y1=soil.k_y1)
    if "slip_sinkage.n1_over_n" in v:
        out["n1"] = soil.n1
    if "grouser.grouser_shear_factor" in v:
        out["grouser_shear_factor"] = wheel.grouser_shear_factor
    if "grouser.grouser_height" in v:
        out["grouser_height"] = wheel.grouser_height
    return out


def soil_summary(groups, params, x) -> dict:
    """Calibrated soil values of the first group (SI; phi in degrees)."""
    soil, wheel = apply(groups[:1], params, x, frozenset())[0]
    return {"c_Pa": soil.c, "phi_deg": math.degrees(soil.phi), "k_c": soil.k_c, "k_phi": soil.k_phi,
            "n": soil.n, "k_x0_m": soil.k_x0}


def as_array(params, attr):
    return np.array([getattr(p, attr) for p in params], dtype=float)
