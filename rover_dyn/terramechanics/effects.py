"""The named, switchable modelling effects of the contact law.

Each effect owns one or more continuous parameters with a *null value* at which the
contact law is exactly the model without the effect (tested to 1e-12). Switching an
effect off sets its parameters to their null values; switching it on takes them from
the :class:`~rover_dyn.soil.SoilParameters` / :class:`~rover_dyn.soil.WheelParameters`.
The discrepancy workflow searches over exactly this registry.

| effect              | parameters (owner)                  | null          | physics |
|---------------------|-------------------------------------|---------------|---------|
| ``bulldozing``      | bulldozing_scale (soil)             | 0             | Hegedus side-wall force F_s, eqs. (13)–(18) |
| ``rear_contact``    | lam (soil)                          | 0             | contact behind bottom dead centre, theta_r = -acos(1 - lam h/r) |
| ``stress_peak_shift`` | a1 (soil)                         | 0             | theta_m = (a0 + a1 s) theta_f moves forward with slip |
| ``shear_anisotropy``| k_y0 - k_x0, k_x1, k_y1 (soil)      | k_y0 = k_x0, slopes 0 | k_x != k_y, moduli linear in |beta| (JFR 2007) |
| ``slip_sinkage``    | n1 (soil)                           | 0             | n(s) = n + n1 |s| (Ding et al. 2011 form) |
| ``grouser``         | grouser_height (wheel)              | 0             | shearing radius r_s = r + lambda_s h_g (Ding et al. 2011) |
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import UnknownNameError


@dataclass(frozen=True)
class Effect:
    """One switchable effect.

    Attributes:
        name: registry key.
        parameters: the (owner, field) pairs it controls; owner is "soil" or "wheel".
        typical: a typical magnitude of each parameter when the effect is present (used
            to plant effects in synthetic data and as a fit starting point).
        bounds: physical bounds of each parameter for fitting.
        channels: the measurement channels it mainly changes.
        lookalikes: effects whose signatures it resembles.
        description: one line of physics.
    """

    name: str
    parameters: tuple[tuple[str, str], ...]
    typical: tuple[float, ...]
    bounds: tuple[tuple[float, float], ...]
    channels: tuple[str, ...]
    lookalikes: tuple[str, ...]
    description: str


EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect("bulldozing", (("soil", "bulldozing_scale"),), (1.0,), ((0.0, 5.0),),
               ("Fy",), ("shear_anisotropy",),
               "Hegedus bulldozing resistance on the side wall, F_y = F_u + F_s (eqs. 12-18)"),
        Effect("rear_contact", (("soil", "lam"),), (0.9,), ((0.0, 1.0),),
               ("Fx", "Fz", "T"), ("stress_peak_shift",),
               "soil contact behind the bottom dead centre, theta_r = -acos(1 - lam h / r)"),
        Effect("stress_peak_shift", (("soil", "a1"),), (0.15,), ((-0.4, 0.4),),
               ("Fx", "T", "Fz"), ("rear_contact", "slip_sinkage"),
               "angle of maximum stress shifts with slip, theta_m = (a0 + a1 s) theta_f"),
        Effect("shear_anisotropy", (("soil", "k_y0_minus_k_x0"), ("soil", "k_x1"), ("soil", "k_y1")),
               (-0.023, 0.043, 0.020), ((-0.05, 0.05), (-0.02, 0.2), (-0.02, 0.2)),
               ("Fy", "Fx"), ("bulldozing",),
               "lateral and longitudinal shear moduli differ and grow with |beta| (JFR 2007)"),
        Effect("slip_sinkage", (("soil", "n1"),), (0.4,), ((-0.9, 0.9),),
               ("Fz", "Fx", "T"), ("stress_peak_shift",),
               "sinkage exponent grows with slip, n(s) = n + n1 |s| (Ding et al. 2011)"),
        Effect("grouser", (("wheel", "grouser_height"),), (0.005,), ((0.0, 0.03),),
               ("Fx", "T"), ("shear_anisotropy",),
               "lugs shear the soil at r_s = r + lambda_s h_g (Ding et al. 2011)"),
    )
}

ALL_EFFECTS: frozenset[str] = frozenset(EFFECTS)


def parse_effects(effects) -> frozenset[str]:
    """Normalise an effect selection: None -> all; a comma string or iterable of names.

    Unknown names raise :class:`UnknownNameError` listing the valid ones.
    """
    if effects is None:
        return ALL_EFFECTS
    if isinstance(effects, str):
        effects = [e.strip() for e in effects.split(",") if e.strip()]
    names = frozenset(effects)
    for name in names:
        if name not in EFFECTS:
            raise UnknownNameError("effect", name, EFFECTS)
    return names
