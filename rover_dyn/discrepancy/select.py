"""Model selection: grouped cross-validation, the gates, forward selection with a backward
check, and the held-out evaluation (discrepancy notes, steps 1 and 5–8).

An effect is named only if *every* gate holds against the current model (both fitted
with the same folds):

1. ``information_criterion``: BIC with the noise variance profiled per channel,
   sum_c n_c log(RSS_c / n_c) + k log(m), improves by >= ``ic_min`` (10);
2. ``out_of_fold``: pooled out-of-fold error sqrt(mean(z^2)), z = residual / sigma,
   drops by >= ``oof_drop_min`` (3 %) ...
3. ``folds``: ... and in >= 80 % of the folds (4 of 5);
4. ``channels``: no channel's out-of-fold error rises by > 2 % (a rise counts only when it
   also exceeds two paired standard errors of the squared residuals: wobble at the noise
   level is not a rise), and at least one of the effect's own channels improves by > 2 %;
5. ``parameter``: every parameter of the effect inside its bounds (not at a bound other
   than the null value), at least one parameter >= 3 standard errors from its null value,
   and (several parameters) the joint Wald statistic >= the chi-square quantile of the
   same tail probability (p = 0.0027): a diffuse, ill-conditioned combination of small
   parameters is how a stand-in soaks up a form mismatch;
6. ``bootstrap``: over 200 bootstrap resamples of the training conditions, the effect
   (or its tie family) has the lowest out-of-fold loss among the current model and
   every refitted candidate in >= 70 %.

Before any refit each candidate is screened (:mod:`.candidates`): not identifiable
(index < 0.1) -> never refitted, never named; the score test is reported. Every other
candidate is added and refitted on the training rows; the cross-validation (the
expensive part) runs only for those whose information criterion passes gate 1, since
the others cannot be named whatever their out-of-fold error. Ties: the best passing candidate
and the runner-up (also passing) are tied when their out-of-fold losses differ by less
than one standard error (paired over conditions); the best is added to the model, the
tie is reported with the shared family and what would separate them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from ..terramechanics.effects import EFFECTS, parse_effects
from . import parameters as P
from .calibrate import ModelSpec, Predictor, fit, identifiability
from .candidates import declared_lookalikes, lookalike_matrix, own_channels, screen
from .data import Dataset, split_conditions


@dataclass
class Config:
    """Settings of the workflow (defaults = the discrepancy notes)."""

    baseline_effects: frozenset = frozenset()
    candidates: tuple | None = None
    holdout_fraction: float = 0.25
    n_folds: int = 5
    seed: int = 0
    max_effects: int = 3
    ic_min: float = 10.0
    oof_drop_min: float = 0.03
    fold_win_fraction: float = 0.8
    channel_rise_max: float = 0.02
    own_channel_drop_min: float = 0.02
    z_min: float = 3.0
    bootstrap_min: float = 0.7
    n_bootstrap: int = 200
    sinkage_offset: bool = False
    n_starts: int = 3


@dataclass
class ModelEval:
    """A model fitted on the training rows, with its out-of-fold residuals."""

    spec: ModelSpec
    fit: object
    oof: np.ndarray           # (n_train, n_channels) normalised residuals, NaN = not measured
    error: float              # pooled out-of-fold error (1 = at the noise)
    channel_error: dict
    fold_error: np.ndarray
    cond_loss: np.ndarray     # per training condition, sum of z^2
    ic: float
    fit_seconds: float = 0.0


def _rms(z):
    z = z[np.isfinite(z)]
    return float(np.sqrt(np.mean(z**2))) if z.size else float("nan")


class Selector:
    """Runs the workflow on one dataset; see :func:`diagnose`."""

    def __init__(self, ds: Dataset, config: Config):
        self.ds = ds
        self.cfg = config
        self.pred = Predictor(ds)
        self.train, self.test, fold_row = split_conditions(ds, config.holdout_fraction, config.n_folds, config.seed)
        if self.train.size < 4:
            from ..errors import DataError
            raise DataError(f"{ds.source}: only {self.train.size} training rows: too few to calibrate")
        self.fold = fold_row[self.train]
        self.folds = np.unique(self.fold)
        conds = ds.condition[self.train]
        self.cond_ids, self.cond_of_train = np.unique(conds, return_inverse=True)
        self.nuisance = tuple(P.nuisance_parameters(ds.groups, config.sinkage_offset and "sinkage_m" in ds.y))

    # -- fitting -------------------------------------------------------------------------
    def baseline_spec(self) -> ModelSpec:
        return ModelSpec(frozenset(self.cfg.baseline_effects), self.nuisance, ())

    def starts(self, spec: ModelSpec, base: ModelSpec | None = None, x_base=None):
        if base is None:  # nuisance only: preset and two spread starts
            lo, hi = P.as_array(spec.params, "lower"), P.as_array(spec.params, "upper")
            x0 = np.array([p.null for p in spec.params])
            pat = np.array([(-1.0) ** i for i in range(spec.k)]) * 0.3
            out = [x0, np.clip(x0 + pat, lo, hi), np.clip(x0 - pat, lo, hi)]
            return out[: self.cfg.n_starts]
        x = spec.embed(base, x_base)
        out = []
        for frac in (0.5, 1.0):
            xs = x.copy()
            for j, p in enumerate(spec.params):
                if p.name not in {q.name for q in base.params}:
                    xs[j] = np.clip(p.null + frac * p.typical, p.lower, p.upper)
            out.append(xs)
        return out

    def _ic(self, spec, full) -> float:
        ic = sum(n * math.log(max(rss, 1e-300) / n) for rss, n in full.rss_channel.values() if n > 0)
        return ic + spec.k * math.log(full.m)

    def refit_only(self, spec: ModelSpec, starts) -> ModelEval:
        """Fit on the training rows without cross-validation (enough to apply the
        information-criterion and parameter gates)."""
        full = fit(self.pred, spec, self.train, starts)
        return ModelEval(spec, full, None, float("nan"), {}, np.array([]), np.array([]), self._ic(spec, full))

    def evaluate(self, spec: ModelSpec, starts, full=None) -> ModelEval:
        import time
        t0 = time.perf_counter()
        if full is None:
            full = fit(self.pred, spec, self.train, starts)
        oof = np.full((self.train.size, len(self.ds.channels)), np.nan)
        for f in self.folds:
            tr = self.train[self.fold != f]
            te_mask = self.fold == f
            r = fit(self.pred, spec, tr, [full.x], max_nfev=100)
            oof[te_mask] = self.pred.normalized_matrix(spec, r.x, self.train[te_mask])
        fold_err = np.array([_rms(oof[self.fold == f]) for f in self.folds])
        ch_err = {c: _rms(oof[:, i]) for i, c in enumerate(self.ds.channels)}
        z2 = np.where(np.isfinite(oof), oof**2, 0.0).sum(axis=1)
        cond_loss = np.bincount(self.cond_of_train, weights=z2, minlength=self.cond_ids.size)
        return ModelEval(spec, full, oof, _rms(oof), ch_err, fold_err, cond_loss, self._ic(spec, full),
                         time.perf_counter() - t0)

    # -- gates ---------------------------------------------------------------------------
    def gates(self, cur: ModelEval, cand: ModelEval, effect: str) -> dict:
        cfg = self.cfg
        g = {}
        d_ic = cur.ic - cand.ic
        g["information_criterion"] = {"passed": d_ic >= cfg.ic_min, "value": d_ic,
                                      "text": f"BIC improves by {d_ic:.1f} (needs >= {cfg.ic_min:g})"}
        if cand.oof is None:
            g["cross_validation"] = {"passed": False, "value": None,
                                     "text": "not cross-validated: it cannot pass the information criterion"}
            self._parameter_gate(g, cand, effect)
            return g
        drop = 1.0 - cand.error / cur.error
        g["out_of_fold"] = {"passed": drop >= cfg.oof_drop_min, "value": drop,
                            "text": f"out-of-fold error {cur.error:.3g} -> {cand.error:.3g} ({100 * drop:+.1f} % drop, needs >= {100 * cfg.oof_drop_min:g} %)"}
        wins = int(np.sum(cand.fold_error < cur.fold_error))
        need = int(math.ceil(cfg.fold_win_fraction * len(self.folds)))
        g["folds"] = {"passed": wins >= need, "value": wins,
                      "text": f"better in {wins} of {len(self.folds)} folds (needs {need})"}
        rises = {c: cand.channel_error[c] / cur.channel_error[c] - 1.0 for c in cur.channel_error
                 if np.isfinite(cur.channel_error[c]) and cur.channel_error[c] > 0}
        own = own_channels(effect, self.ds.channels)
        own_drop = {c: -rises[c] for c in own if c in rises}
        worst = max(rises, key=rises.get) if rises else None
        # a rise counts when it exceeds the tolerance *and* two paired standard errors
        # (squared out-of-fold residuals, row by row): noise-level wobble is not a rise
        sig_rise = {}
        for i, c in enumerate(self.ds.channels):
            d = cand.oof[:, i] ** 2 - cur.oof[:, i] ** 2
            d = d[np.isfinite(d)]
            t = d.mean() / (d.std(ddof=1) / math.sqrt(d.size)) if d.size > 2 and d.std() > 0 else 0.0
            sig_rise[c] = t > 2.0
        ok_rise = all(v <= cfg.channel_rise_max or not sig_rise.get(c, True) for c, v in rises.items())
        ok_own = any(v > cfg.own_channel_drop_min for v in own_drop.values())
        txt = (f"worst channel change {worst} {100 * rises[worst]:+.1f} % (max +{100 * cfg.channel_rise_max:g} %); "
               if worst else "") + (f"own channels {', '.join(f'{c} {-100 * v:+.1f} %' for c, v in own_drop.items())}"
                                    if own_drop else "none of its own channels is measured")
        g["channels"] = {"passed": ok_rise and ok_own, "value": rises, "text": txt}
        self._parameter_gate(g, cand, effect)
        return g

    def _parameter_gate(self, g, cand, effect):
        cfg = self.cfg
        idx = [j for j, p in enumerate(cand.spec.params) if p.effect == effect]
        x = cand.fit.x[idx]
        null = np.array([cand.spec.params[j].null for j in idx])
        cov = cand.fit.cov[np.ix_(idx, idx)]
        try:
            wald = float((x - null) @ np.linalg.pinv(cov) @ (x - null))
        except np.linalg.LinAlgError:
            wald = 0.0
        k = len(idx)
        need_w = float(stats.chi2.isf(2 * stats.norm.sf(cfg.z_min), k))
        at_bound = []
        for j in idx:
            p = cand.spec.params[j]
            tol = 1e-3 * (p.upper - p.lower)
            for bound in (p.lower, p.upper):
                if abs(cand.fit.x[j] - bound) < tol and abs(bound - p.null) > tol:
                    at_bound.append(p.name)
        z_max = float(np.max(np.abs(x - null) / np.maximum(cand.fit.se[idx], 1e-300)))
        zs = ", ".join(f"{cand.spec.params[j].name.split('.')[-1]} = {cand.fit.x[j]:.4g} ± {cand.fit.se[j]:.2g}" for j in idx)
        g["parameter"] = {"passed": wald >= need_w and z_max >= cfg.z_min and not at_bound, "value": wald,
                          "text": f"{zs}; largest |z| {z_max:.1f} (needs >= {cfg.z_min:g})"
                                  + (f", joint Wald {wald:.1f} (needs >= {need_w:.1f})" if k > 1 else "")
                                  + (f"; at a bound: {', '.join(at_bound)}" if at_bound else "")}

    def bootstrap(self, evals: dict, cur: ModelEval, family) -> float:
        rng = np.random.default_rng(self.cfg.seed + 12345)
        names = ["<current>"] + list(evals)
        L = np.vstack([cur.cond_loss] + [evals[n].cond_loss for n in evals])
        n = L.shape[1]
        wins = 0
        for _ in range(self.cfg.n_bootstrap):
            idx = rng.integers(0, n, n)
            tot = L[:, idx].sum(axis=1)
            if names[int(np.argmin(tot))] in family:
                wins += 1
        return wins / self.cfg.n_bootstrap

    # -- the loop ------------------------------------------------------------------------
    def run(self) -> dict:
        cfg, ds = self.cfg, self.ds
        library = [e for e in EFFECTS if e not in cfg.baseline_effects]
        if cfg.candidates is not None:
            library = [e for e in library if e in set(cfg.candidates)]
        base_spec = self.baseline_spec()
        cur = self.evaluate(base_spec, self.starts(base_spec))
        baseline = cur
        steps, removed = [], []
        leaderboard = {}
        for step in range(cfg.max_effects + 1):
            cands = [e for e in library if e not in cur.spec.effects and e not in removed]
            if not cands:
                break
            scr = screen(self.pred, cur.spec, cur.fit, self.train, cands)
            look = lookalike_matrix(scr)
            ranked = sorted(cands, key=lambda e: -scr[e].score)
            to_fit = [e for e in ranked if scr[e].identifiable]
            evals, refits, gates, entries = {}, {}, {}, {}
            for e in to_fit:
                spec_e = cur.spec.with_effect(e, ds.groups)
                ref = self.refit_only(spec_e, self.starts(spec_e, cur.spec, cur.fit.x))
                if cur.ic - ref.ic >= cfg.ic_min:  # only then can it pass: cross-validate
                    evals[e] = self.evaluate(spec_e, None, full=ref.fit)
                    gates[e] = self.gates(cur, evals[e], e)
                else:
                    refits[e] = ref
                    gates[e] = self.gates(cur, ref, e)
            passing = [e for e in evals if all(v["passed"] for v in gates[e].values())]
            passing.sort(key=lambda e: evals[e].error)
            chosen, tie, stab = None, None, None
            if passing:
                best = passing[0]
                family = {best}
                if len(passing) > 1:
                    u = passing[1]
                    d = evals[u].cond_loss - evals[best].cond_loss
                    se = float(np.sqrt(d.size) * np.std(d, ddof=1)) if d.size > 1 else float("inf")
                    if d.sum() < se:
                        tie = {"named": best, "tied_with": u, "loss_difference": float(d.sum()), "standard_error": se,
                               "declared_lookalikes": declared_lookalikes(best, u),
                               "separate_by": separating_measurements(best, u, ds.channels)}
                        family.add(u)
                stab = self.bootstrap(evals, cur, family)
                gates[best]["bootstrap"] = {"passed": stab >= cfg.bootstrap_min, "value": stab,
                                            "text": f"wins {100 * stab:.0f} % of {cfg.n_bootstrap} bootstrap resamples of conditions (needs {100 * cfg.bootstrap_min:g} %)"}
                for e in passing[1:]:
                    s_e = self.bootstrap(evals, cur, {e})
                    gates[e]["bootstrap"] = {"passed": s_e >= cfg.bootstrap_min, "value": s_e,
                                             "text": f"wins {100 * s_e:.0f} % of bootstrap resamples (the best candidate is {best})"}
                if stab >= cfg.bootstrap_min:
                    chosen = best
            for e in cands:
                s = scr[e]
                ent = {"name": e, "step": step + 1, "identifiability": s.identifiability,
                       "score": s.score, "score_dof": s.score_dof, "score_p": s.score_p,
                       "signature_channels": {c: round(v, 3) for c, v in s.channel_share.items()}}
                if e in evals or e in refits:
                    ev = evals.get(e) or refits[e]
                    ent.update(out_of_fold_error=ev.error if e in evals else None, out_of_fold_error_current=cur.error,
                               delta_ic=cur.ic - ev.ic,
                               parameters={p.name: {"value": float(ev.fit.x[j]), "se": float(ev.fit.se[j])}
                                           for j, p in enumerate(ev.spec.params) if p.effect == e},
                               gates={k: {"passed": bool(v["passed"]), "text": v["text"]} for k, v in gates[e].items()})
                ent["outcome"], ent["why"] = self._why(e, s, evals, gates, chosen, tie, to_fit, ranked)
                entries[e] = ent
                prev = leaderboard.get(e)
                ent["history"] = (prev["history"] if prev else []) + [
                    {"step": step + 1, "outcome": ent["outcome"], "why": ent["why"]}]
                leaderboard[e] = ent  # the latest step where it was considered ...
                tied_before = [h for h in ent["history"][:-1] if h["outcome"] == "tied"]
                if tied_before and ent["outcome"] != "named":  # ... but a tie is never forgotten
                    h = tied_before[-1]
                    ent["outcome"] = "tied"
                    ent["why"] = f"step {h['step']}: {h['why']}; step {step + 1}: {ent['history'][-1]['why']}"
            step_rec = {"step": step + 1, "current_effects": sorted(cur.spec.effects),
                        "current_out_of_fold_error": cur.error, "candidates": [entries[e] for e in ranked],
                        "lookalike_cosines": {k: round(v, 3) for k, v in look.items()}, "named": chosen,
                        "tie": tie}
            steps.append(step_rec)
            if chosen is None or len(cur.spec.named) >= cfg.max_effects:
                break
            new = evals[chosen]
            # backward check: does every earlier named effect still earn its place?
            for e in list(new.spec.named[:-1]):
                spec_wo = new.spec.without_effect(e)
                ev_wo = self.evaluate(spec_wo, [spec_wo.embed(new.spec, new.fit.x)])
                keeps = (ev_wo.ic - new.ic >= cfg.ic_min) and (ev_wo.error >= new.error * (1 + cfg.oof_drop_min))
                step_rec.setdefault("backward_check", []).append(
                    {"effect": e, "kept": bool(keeps), "delta_ic": ev_wo.ic - new.ic,
                     "out_of_fold_without": ev_wo.error, "out_of_fold_with": new.error})
                if not keeps:
                    removed.append(e)
                    new = ev_wo
            cur = new
        return {"baseline": baseline, "final": cur, "steps": steps, "leaderboard": leaderboard, "removed": removed}

    def _why(self, e, s, evals, gates, chosen, tie, to_fit, ranked):
        if e == chosen:
            return "named", "passed every gate" + (f" (tie with {tie['tied_with']})" if tie else "")
        if not s.identifiable:
            if s.raw_norm == 0.0:
                return "not_identifiable", "no signature in the measured channels (the data cannot see it)"
            return "not_identifiable", (f"not identifiable with this data: identifiability index {s.identifiability:.3f} < 0.1 "
                                        "(the soil parameters absorb its signature)")
        if tie and e == tie["tied_with"]:  # judged with the family (its own bootstrap is shared)
            return "tied", (f"tied with {tie['named']} (out-of-fold loss within one standard error"
                            + (", a declared look-alike" if tie["declared_lookalikes"] else "")
                            + f"); to separate them: {tie['separate_by']}")
        failed = [k for k, v in gates[e].items() if not v["passed"]]
        if failed:
            return "failed_gates", "; ".join(f"{k}: {gates[e][k]['text']}" for k in failed)
        return "lost", f"passed the gates but {chosen} fits better out of fold"


def separating_measurements(a: str, b: str, channels) -> str:
    """Plain-words hint of which extra measurements would separate two effects."""
    need = set(own_channels(a, ("Fx_N", "Fy_N", "T_Nm", "sinkage_m"))) ^ set(own_channels(b, ("Fx_N", "Fy_N", "T_Nm", "sinkage_m")))
    missing = sorted(c for c in need if c not in channels)
    tips = []
    if missing:
        tips.append("measure " + ", ".join(missing))
    if {"bulldozing", "shear_anisotropy"} & {a, b}:
        tips.append("a wider slip-angle range and slip levels near 1 (the shear part vanishes at s = 1, bulldozing does not)")
    if {"rear_contact", "stress_peak_shift", "slip_sinkage"} & {a, b}:
        tips.append("sinkage and torque over the full slip range, several loads")
    if "grouser" in {a, b}:
        tips.append("the same soil with a smooth and a lugged wheel")
    return "; ".join(tips) or "more conditions (slip, slip angle, load)"


REGISTRY_FIELDS = {"bulldozing": ("bulldozing_scale",), "rear_contact": ("lam",), "stress_peak_shift": ("a1",),
                   "shear_anisotropy": ("k_y0_minus_k_x0", "k_x1", "k_y1"), "slip_sinkage": ("n1",),
                   "grouser": ("grouser_shear_factor", "grouser_height")}


def heldout_rmse(sel: Selector, ev: ModelEval) -> tuple[dict, dict]:
    """Per-channel RMSE [channel unit] and noise-normalised RMSE of ``ev`` on the held-out rows."""
    ds = sel.ds
    rows = sel.test
    pred, _ = sel.pred.predict(ev.spec, ev.fit.x, rows)
    rmse, norm = {}, {}
    for c in ds.channels:
        y = ds.y[c][rows]
        ok = np.isfinite(y)
        if not ok.any():
            rmse[c] = norm[c] = None
            continue
        e = y[ok] - pred[c][ok]
        rmse[c] = float(np.sqrt(np.mean(e**2)))
        norm[c] = float(np.sqrt(np.mean((e / ds.sigma_row[c][rows][ok]) ** 2)))
    return rmse, norm


def describe_fit(sel: Selector, ev: ModelEval) -> dict:
    """Fitted soil values and named-effect parameters (registry fields) of a model."""
    ds = sel.ds
    eff = {}
    reg = P.registry_values(ds.groups, ev.spec.params, ev.fit.x)
    for e in ev.spec.named:
        idx = [j for j, p in enumerate(ev.spec.params) if p.effect == e]
        eff[e] = {"internal": {ev.spec.params[j].name: {"value": float(ev.fit.x[j]), "se": float(ev.fit.se[j])} for j in idx},
                  "registry": {k: v for k, v in reg.items() if k in REGISTRY_FIELDS[e]}}
    nuis = {p.name: {"value": float(ev.fit.x[j]), "se": float(ev.fit.se[j])} for j, p in enumerate(ev.spec.params) if p.effect is None}
    at_bounds = [p.name for j, p in enumerate(ev.spec.params)
                 if min(ev.fit.x[j] - p.lower, p.upper - ev.fit.x[j]) < 1e-3 * (p.upper - p.lower)]
    return {"effects": sorted(ev.spec.effects), "named": list(ev.spec.named), "nuisance_log_multipliers": nuis,
            "parameters_at_bounds": at_bounds,
            "soil_first_group": P.soil_summary(ds.groups, ev.spec.params, ev.fit.x), "effect_parameters": eff,
            "identifiability": identifiability(ev.fit, ev.spec)}
