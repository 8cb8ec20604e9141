"""Calibration of a model (baseline effects + fitted effects) to single-wheel data:
predictions at the quasi-static sinkage, noise-weighted residuals, bounded least squares.

A :class:`ModelSpec` is the set of effects switched on plus the list of fitted
parameters (nuisance soil parameters and the parameters of the effects named so far).
Predictions go through exactly the contact law the rover simulation uses
(:func:`rover_dyn.terramechanics.contact.pack_parameters`, :func:`quasi_static_sinkage`,
:func:`wheel_forces_array`), so an effect named here is the effect that is simulated.

Fitting: ``scipy.optimize.least_squares`` (trust-region reflective, bounds) on the
residuals (model - measured) / sigma of every channel, in the internal coordinates of
:mod:`.library` (log-multipliers for the soil), from a few starts; the best cost wins
(:func:`fit`); :func:`fit_widening` then widens any soil bound the optimum sits on to
its physical limit and refits (plausible -> physical ranges of :mod:`.library`; a soil
parameter still at a physical bound is a *suspect*, :func:`suspects`); :func:`fit_all` keeps every start's optimum (multi-start: distinct optima
that fit equally well are look-alike calibrations). :func:`spread_starts` gives
space-filling starts inside the bounds (a Latin hypercube on the middle of each range).
Parameter covariance: s^2 (J^T J)^+ with s^2 = RSS / (m - p) (the reduced chi-square, so
standard errors do not depend on the noise estimate being exact).

Per-group parameters (joint calibration of several wheels on one soil): a parameter named
``NAME@G`` (G the group index) acts on group G only, in place of ``NAME``; every other
parameter is shared by all groups.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from ..errors import ParameterError
from ..terramechanics import ContactModel, quasi_static_sinkage, wheel_forces_array
from ..terramechanics.contact import OUT_FX, OUT_FY, OUT_T, pack_parameters
from ..terramechanics.slip import advance_faded
from . import library as P

#: Residual assigned to a row whose load the model cannot carry (wheel buried), and to
#: every row at parameters that make an invalid soil or wheel together.
FAIL_RESIDUAL = 1e3
#: Separator of a per-group parameter name, ``NAME@G``.
GROUP_SEP = "@"
#: A start is placed this far inside the bounds (fraction of the range): the optimiser's
#: reflective steps need an interior start.
START_MARGIN = 1e-9
#: Space-filling starts cover the middle of each range (a fraction of the range centred
#: on its midpoint): starts on the bounds themselves waste the optimiser's first steps.
START_SPAN = 0.8


@dataclass(frozen=True)
class ModelSpec:
    """Effects switched on and the fitted parameters (nuisance first)."""

    effects: frozenset
    params: tuple
    named: tuple = ()  # effects added by the workflow, in order
    contact_law: str | None = None  # None: the Predictor's law (terramechanics.contact.CONTACT_LAWS)

    @property
    def k(self) -> int:
        return len(self.params)

    def with_effect(self, effect, groups) -> ModelSpec:
        return dataclasses.replace(
            self,
            effects=self.effects | {effect},
            params=self.params + tuple(P.effect_parameters(effect, groups)),
            named=self.named + (effect,),
        )

    def without_effect(self, effect) -> ModelSpec:
        return dataclasses.replace(
            self,
            effects=self.effects - {effect},
            params=tuple(p for p in self.params if p.effect != effect),
            named=tuple(e for e in self.named if e != effect),
        )

    def with_law(self, contact_law: str) -> ModelSpec:
        """The same effects and parameters under another contact law."""
        return dataclasses.replace(self, contact_law=contact_law)

    def widened(self, hits) -> ModelSpec:
        """This spec with the bounds ``hits`` (``(name, side)`` pairs) at their physical limits."""
        sides = {}
        for name, side in hits:
            sides.setdefault(name, []).append(side)
        params = []
        for p in self.params:
            for side in sides.get(p.name, ()):
                p = p.widened(side)
            params.append(p)
        return dataclasses.replace(self, params=tuple(params))

    def embed(self, other: ModelSpec, x_other) -> np.ndarray:
        """Internal coordinates for this spec from those of ``other`` (missing ones at null)."""
        v = {p.name: xi for p, xi in zip(other.params, x_other)}
        return np.array([v.get(p.name, p.null) for p in self.params], dtype=float)


class Predictor:
    """Model predictions for the rows of a :class:`~.data.Dataset`."""

    def __init__(self, ds, contact_law: str = "bekker"):
        self.ds = ds
        self.contact_law = contact_law  # terramechanics.contact.CONTACT_LAWS
        self._models = {}

    def law(self, spec: ModelSpec) -> str:
        """The contact law of ``spec`` (its own, else this predictor's)."""
        return spec.contact_law or self.contact_law

    def _model(self, gi, soil, wheel, effects, law=None):
        law = law or self.contact_law
        key = (gi, effects, law)
        base = self._models.get(key)
        if base is None:
            base = ContactModel(soil, wheel, effects, contact_law=law)
            self._models[key] = base
        m = copy.copy(base)  # same nodes and weights; new packed parameters
        object.__setattr__(m, "soil", soil)
        object.__setattr__(m, "wheel", wheel)
        object.__setattr__(m, "params", pack_parameters(soil, wheel, effects, law))
        return m

    def predict(self, spec: ModelSpec, x, rows=None) -> tuple[dict, np.ndarray]:
        """Channel -> (len(rows),) predictions and a boolean array of failed rows."""
        ds = self.ds
        rows = np.arange(len(ds)) if rows is None else np.asarray(rows, dtype=int)
        pos = np.full(len(ds), -1)
        pos[rows] = np.arange(rows.size)
        out = {c: np.full(rows.size, np.nan) for c in ds.channels}
        failed = np.zeros(rows.size, dtype=bool)
        try:
            pairs = apply_groups(ds.groups, spec.params, x, spec.effects)
        except ParameterError:
            # a combination of parameters each inside its bounds that the soil/wheel checks
            # reject together (e.g. n1 and n2 - n1 with |n2| >= n): every row fails, so the
            # optimiser's step is refused (a barrier, never a clamp)
            failed[:] = True
            return out, failed
        offset = 0.0
        for p, xi in zip(spec.params, x):
            if p.name == "sinkage_offset":
                offset = float(xi)
        for gi, (g, (soil, wheel)) in enumerate(zip(ds.groups, pairs)):
            sel = g.rows[pos[g.rows] >= 0]
            if sel.size == 0:
                continue
            m = self._model(gi, soil, wheel, spec.effects, self.law(spec))
            s, b, w = ds.slip[sel], ds.beta[sel], ds.load[sel]
            lat = None if ds.lateral_ratio is None else ds.lateral_ratio[sel]
            try:
                h = quasi_static_sinkage(m, w, s, b, lateral_ratio=lat)
            except ParameterError:
                h = np.empty(sel.size)
                for j in range(sel.size):
                    try:
                        lj = None if lat is None else lat[j]
                        h[j] = quasi_static_sinkage(m, w[j], s[j], b[j], lateral_ratio=lj)[0]
                    except ParameterError:
                        h[j] = np.nan
            bad = ~np.isfinite(h)
            hh = np.where(bad, 0.5 * wheel.radius, h)
            f = wheel_forces_array(m, s, b, hh, lateral_ratio=lat)
            # a wheel centre barely advancing meets no rolling resistance, as in the rollouts
            adv = None if ds.advance_speed is None else ds.advance_speed[sel]
            f = advance_faded(m, f, b, hh, adv, lateral_ratio=lat)
            idx = pos[sel]
            failed[idx] = bad
            for c in out:
                if c == "Fx_N":
                    out[c][idx] = f[:, OUT_FX]
                elif c == "Fy_N":
                    out[c][idx] = f[:, OUT_FY]
                elif c == "T_Nm":
                    out[c][idx] = f[:, OUT_T]
                elif c == "sinkage_m":
                    out[c][idx] = hh - offset
        return out, failed

    def residuals(self, spec, x, rows) -> np.ndarray:
        """Weighted residuals (model - measured) / sigma, channel-major over finite entries."""
        pred, failed = self.predict(spec, x, rows)
        parts = []
        for c in self.ds.channels:
            y = self.ds.y[c][rows]
            ok = np.isfinite(y)
            r = (pred[c] - y) / self.ds.sigma_row[c][rows]
            r = np.where(failed, FAIL_RESIDUAL, r)
            parts.append(r[ok])
        return np.concatenate(parts)

    def normalized_matrix(self, spec, x, rows) -> np.ndarray:
        """(len(rows), n_channels) of (measured - model) / sigma, NaN where not measured,
        :data:`FAIL_RESIDUAL` where the model cannot carry the load."""
        z, failed = self.normalized(spec, x, rows)
        measured = np.column_stack([np.isfinite(self.ds.y[c][rows]) for c in self.ds.channels])
        return np.where(failed[:, None] & measured, FAIL_RESIDUAL, z)

    def normalized(self, spec, x, rows) -> tuple[np.ndarray, np.ndarray]:
        """``(z, failed)``: (len(rows), n_channels) of (measured - model) / sigma, NaN where
        not measured *or where the model failed*, and the (len(rows),) failed rows (the
        wheel buried at the row's load, or an invalid soil): a failure is counted, never
        scored as a residual (a 1000-sigma stand-in would decide every comparison)."""
        pred, failed = self.predict(spec, x, rows)
        cols = []
        for c in self.ds.channels:
            y = self.ds.y[c][rows]
            z = (y - pred[c]) / self.ds.sigma_row[c][rows]
            cols.append(np.where(failed, np.nan, z))
        return np.column_stack(cols), failed


@dataclass
class FitResult:
    """One bounded least-squares fit.

    Attributes:
        x: internal coordinates at the optimum.
        cost: 0.5 * sum of squared weighted residuals.
        m: number of residuals; jac: (m, k) weighted Jacobian at x.
        cov: (k, k) covariance of x (reduced chi-square scaled); se: its sqrt diagonal.
        rss_channel: channel -> (weighted RSS, count) at x on the fitted rows.
        nfev: residual evaluations used.
        widened: ``(name, side)`` bounds widened to their physical limit (:func:`fit_widening`).
    """

    x: np.ndarray
    cost: float
    m: int
    jac: np.ndarray
    cov: np.ndarray
    se: np.ndarray
    rss_channel: dict
    nfev: int
    success: bool
    singular_values: np.ndarray = field(default=None)
    widened: tuple = ()


def split_group_name(name: str) -> tuple[str, int | None]:
    """``"NAME@G"`` -> ``("NAME", G)``; a shared name -> ``(name, None)``."""
    if GROUP_SEP in name:
        base, g = name.rsplit(GROUP_SEP, 1)
        return base, int(g)
    return name, None


def apply_groups(groups, params, x, effects):
    """(soil, wheel) per group, as :func:`.library.apply`, with per-group parameters
    (``NAME@G``) acting on their group only."""
    if not any(GROUP_SEP in p.name for p in params):
        return P.apply(groups, params, x, effects)
    out = []
    for gi, g in enumerate(groups):
        ps, xs = [], []
        for p, xi in zip(params, x):
            base, owner = split_group_name(p.name)
            if owner is None or owner == gi:
                ps.append(p if owner is None else dataclasses.replace(p, name=base))
                xs.append(xi)
        out += P.apply([g], ps, xs, effects)
    return out


def spread_starts(spec: ModelSpec, n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` space-filling starts inside the bounds: the null point first, then a Latin
    hypercube over the middle :data:`START_SPAN` of each parameter's range."""
    lo = P.as_array(spec.params, "lower")
    hi = P.as_array(spec.params, "upper")
    null = np.clip(P.as_array(spec.params, "null"), lo, hi)
    out = [null]
    m = n - 1
    if m <= 0 or spec.k == 0:
        return out[: max(n, 1)]
    rng = np.random.default_rng(seed)
    u = (np.argsort(rng.random((spec.k, m)), axis=1).T + rng.random((m, spec.k))) / m
    mid, half = 0.5 * (lo + hi), 0.5 * START_SPAN * (hi - lo)
    out += [mid + (2.0 * ui - 1.0) * half for ui in u]
    return out


#: A coordinate within this fraction of its range from a bound is at the bound.
AT_BOUND_REL = 1e-3
#: At most this many widening rounds (each widens every bound hit in the previous fit).
MAX_WIDEN_ROUNDS = 3


def bound_hits(spec: ModelSpec, x, rel: float = AT_BOUND_REL) -> list[tuple[str, str]]:
    """``(name, side)`` of every coordinate within ``rel`` of its range from a bound."""
    out = []
    for j, p in enumerate(spec.params):
        tol = rel * (p.upper - p.lower)
        if p.upper > p.lower and x[j] - p.lower < tol:
            out.append((p.name, "lower"))
        if p.upper > p.lower and p.upper - x[j] < tol:
            out.append((p.name, "upper"))
    return out


def suspects(spec: ModelSpec, x) -> list[dict]:
    """Nuisance (soil) parameters at a bound that cannot widen any further: the data push
    them beyond the physical range, so they are standing in for physics the model lacks."""
    out = []
    for name, side in bound_hits(spec, x):
        p = _param(spec, name)
        if p.effect is None and not p.can_widen(side):
            out.append({"parameter": name, "side": side})
    return out


def fit_widening(pred, spec: ModelSpec, rows, starts, max_nfev=300) -> tuple[FitResult, ModelSpec]:
    """:func:`fit`, then :func:`widen_fit`. Returns the fit and the spec with its final
    bounds; ``FitResult.widened`` lists the ``(name, side)`` bounds that were widened."""
    return widen_fit(pred, spec, rows, fit(pred, spec, rows, starts, max_nfev), max_nfev)


def widen_fit(pred, spec: ModelSpec, rows, res: FitResult, max_nfev=300) -> tuple[FitResult, ModelSpec]:
    """While the optimum ``res`` has parameters at a bound that can widen (plausible ->
    physical, :class:`~.library.FitParameter`), widen those bounds and refit from the
    optimum (the other starts are not repeated: the optimum is where the data pushed).
    Returns the final fit (``nfev`` summed, ``widened`` set) and the widened spec."""
    widened, nfev = [], res.nfev
    for _ in range(MAX_WIDEN_ROUNDS):
        hits = [(n, side) for n, side in bound_hits(spec, res.x) if _param(spec, n).can_widen(side)]
        if not hits:
            break
        x_prev = res.x
        spec = spec.widened(hits)
        widened += hits
        res = fit(pred, spec, rows, [x_prev], max_nfev)
        nfev += res.nfev
    res.nfev = nfev
    res.widened = tuple(widened)
    return res, spec


def _param(spec: ModelSpec, name: str):
    return next(p for p in spec.params if p.name == name)


def free_covariance(result: FitResult, spec: ModelSpec) -> tuple[np.ndarray, np.ndarray]:
    """(cov, se) with the coordinates at a bound held fixed (their rows and columns 0):
    at an active bound the constrained optimum is the optimum of the other coordinates
    (the bounded parameter cannot move towards the data), so the Gauss-Newton covariance
    is that of the free coordinates."""
    pinned = {n for n, _ in bound_hits(spec, result.x)}
    free = np.array([p.name not in pinned for p in spec.params], dtype=bool)
    k = spec.k
    cov = np.zeros((k, k))
    if free.any():
        J = result.jac[:, free]
        m = J.shape[0]
        s2 = 2.0 * result.cost / max(m - int(free.sum()), 1)
        _, sv, Vt = np.linalg.svd(J, full_matrices=False)
        tol = sv.max(initial=0.0) * 1e-10
        inv = np.where(sv > tol, 1.0 / np.where(sv > tol, sv, 1.0) ** 2, 0.0)
        cov[np.ix_(free, free)] = (Vt.T * inv) @ Vt * s2
    return cov, np.sqrt(np.maximum(np.diag(cov), 0.0))


def at_bounds(spec: ModelSpec, x, rel: float = 1e-3) -> list[str]:
    """Names of the parameters within ``rel`` of their range from a bound."""
    return [
        p.name
        for j, p in enumerate(spec.params)
        if p.upper > p.lower and min(x[j] - p.lower, p.upper - x[j]) < rel * (p.upper - p.lower)
    ]


#: Name suffix of a parameter reported on a joint validity limit (:func:`at_joint_limits`).
JOINT_LIMIT = " (on a joint limit)"


def _valid(pred: Predictor, spec: ModelSpec, x) -> bool:
    """Whether every group's soil and wheel at ``x`` pass their checks and pack for the law."""
    try:
        for soil, wheel in apply_groups(pred.ds.groups, spec.params, x, spec.effects):
            pack_parameters(soil, wheel, spec.effects, pred.law(spec))
    except ParameterError:
        return False
    return True


def at_joint_limits(pred: Predictor, spec: ModelSpec, x, rel: float = 1e-3) -> list[str]:
    """Parameters that sit on a limit two or more of them set together (each inside its own
    bounds; e.g. slip and skid sinkage, n2 = n1 + (n2 - n1) with |n2| < n): a step of ``rel``
    of the parameter's range, inside its box, either way, makes the soil invalid. The fit's
    barrier (:meth:`Predictor.predict`) holds such a fit there without it being at a bound;
    reported as ``NAME (on a joint limit)`` beside :func:`at_bounds`."""
    x = np.asarray(x, dtype=float)
    if not _valid(pred, spec, x):
        return []
    out = []
    for j, p in enumerate(spec.params):
        step = rel * (p.upper - p.lower)
        if step <= 0.0:
            continue
        for sign in (-1.0, 1.0):
            xs = x.copy()
            xs[j] = min(max(x[j] + sign * step, p.lower), p.upper)
            if xs[j] != x[j] and not _valid(pred, spec, xs):
                out.append(p.name + JOINT_LIMIT)
                break
    return out


def at_bounds_or_joint_limits(pred: Predictor, spec: ModelSpec, x) -> list[str]:
    """:func:`at_bounds` and then :func:`at_joint_limits`: every parameter a bound or a joint
    limit holds (what a calibration and a fit description report as at bounds)."""
    return at_bounds(spec, x) + at_joint_limits(pred, spec, x)


def _result(pred: Predictor, rows, res, nfev: int) -> FitResult:
    J = res.jac
    m, k = J.shape
    dof = max(m - k, 1)
    s2 = 2.0 * res.cost / dof
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    tol = sv.max(initial=0.0) * 1e-10
    inv = np.where(sv > tol, 1.0 / np.where(sv > tol, sv, 1.0) ** 2, 0.0)
    cov = (Vt.T * inv) @ Vt * s2
    r = res.fun
    rss, start = {}, 0
    for c in pred.ds.channels:
        cnt = int(np.isfinite(pred.ds.y[c][rows]).sum())
        rss[c] = (float(np.sum(r[start : start + cnt] ** 2)), cnt)
        start += cnt
    return FitResult(
        res.x, float(res.cost), m, J, cov, np.sqrt(np.maximum(np.diag(cov), 0.0)), rss, nfev, bool(res.success), sv
    )


def fit_all(pred: Predictor, spec: ModelSpec, rows, starts, max_nfev=300) -> list[FitResult]:
    """Bounded least squares from each start: one :class:`FitResult` per start, in the
    order of ``starts`` (each with its own ``nfev``)."""
    lo = P.as_array(spec.params, "lower")
    hi = P.as_array(spec.params, "upper")
    fun = lambda x: pred.residuals(spec, x, rows)  # noqa: E731
    out = []
    for x0 in starts:
        x0 = np.clip(np.asarray(x0, dtype=float), lo + START_MARGIN * (hi - lo), hi - START_MARGIN * (hi - lo))
        res = optimize.least_squares(
            fun,
            x0,
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
            diff_step=1e-4,
            xtol=1e-10,
            ftol=1e-10,
            gtol=1e-10,
            max_nfev=max_nfev,
        )
        out.append(_result(pred, rows, res, int(res.nfev)))
    return out


def fit(pred: Predictor, spec: ModelSpec, rows, starts, max_nfev=300) -> FitResult:
    """Bounded least squares from each start; the lowest cost wins (``nfev``: the total)."""
    results = fit_all(pred, spec, rows, starts, max_nfev)
    best = min(results, key=lambda r: r.cost)  # the first of equal costs, as before
    best.nfev = sum(r.nfev for r in results)
    return best


def identifiability(result: FitResult, spec: ModelSpec) -> dict:
    """Singular values of the weighted Jacobian (columns scaled to unit norm) and the
    poorly determined directions (relative singular value < 1e-3) in plain words."""
    J = result.jac
    norms = np.linalg.norm(J, axis=0)
    names = [p.name for p in spec.params]
    fixed = [names[i] for i in range(len(names)) if norms[i] == 0.0]
    Js = J / np.where(norms > 0, norms, 1.0)
    _, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    rel = sv / sv.max() if sv.size and sv.max() > 0 else sv
    weak = []
    for j in np.flatnonzero(rel < 1e-3):
        v = Vt[j]
        big = np.argsort(-np.abs(v))[:3]
        combo = " ".join(f"{v[i]:+.2f}*{names[i]}" for i in big if abs(v[i]) > 0.1)
        weak.append({"relative_singular_value": float(rel[j]), "direction": combo})
    return {
        "relative_singular_values": [float(r) for r in rel],
        "parameters": names,
        "no_sensitivity": fixed,
        "poorly_determined": weak,
        "merged_by_construction": "k_c and k_phi scaled together (one width: only k_c/b + k_phi is identifiable)",
    }
