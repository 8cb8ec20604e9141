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
   every candidate that passed gates 1-5 in >= 70 % (a candidate that fails a gate is
   not a viable explanation and does not compete: with two real effects, each alone
   explains a different part of the data).

Joint step: when no single candidate passes but several pass the information criterion,
the pairs among the top three (not declared look-alikes, each passing every gate alone
but the channel gate) are added together and must pass every gate as a pair *and* bring
every channel to within 1.5 x the noise out of fold (two real effects in different
channels: either alone can worsen a channel through the shared soil parameters; two
stand-ins together rarely close a gap that comes from elsewhere).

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
from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..terramechanics.effects import EFFECTS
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


#: A pair named in the joint step must bring every channel's out-of-fold error to within
#: this multiple of the noise: two stand-ins together rarely close a gap from elsewhere.
JOINT_CLOSURE = 1.5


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
        new = {q.name for q in base.params}
        out = []
        # from the current fit with the effect at half and full typical size, and from the
        # preset soil with the effect at typical size (the current calibration may sit in a
        # corner that only the missing effect forced it into)
        for frac, from_preset in ((0.5, False), (1.0, False), (1.0, True)):
            xs = x.copy()
            for j, p in enumerate(spec.params):
                if p.name not in new:
                    xs[j] = np.clip(p.null + frac * p.typical, p.lower, p.upper)
                elif from_preset and p.effect is None:
                    xs[j] = p.null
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
    def gates(self, cur: ModelEval, cand: ModelEval, effect) -> dict:
        """The gates of ``cand`` (the current model plus ``effect``, or a tuple of effects
        added together) against ``cur``."""
        cfg = self.cfg
        g = {}
        if isinstance(effect, tuple):
            g_all = self.gates(cur, cand, effect[0])
            own = [c for e in effect for c in own_channels(e, self.ds.channels)]
            g_all.pop("parameter", None)
            for e in effect:
                gp = {}
                self._parameter_gate(gp, cand, e)
                g_all[f"parameter:{e}"] = gp["parameter"]
            if "channels" in g_all:
                g_all["channels"] = self._channel_gate(cur, cand, own)
            return g_all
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
        g["channels"] = self._channel_gate(cur, cand, own_channels(effect, self.ds.channels))
        self._parameter_gate(g, cand, effect)
        return g

    def _channel_gate(self, cur, cand, own):
        cfg = self.cfg
        rises = {c: cand.channel_error[c] / cur.channel_error[c] - 1.0 for c in cur.channel_error
                 if np.isfinite(cur.channel_error[c]) and cur.channel_error[c] > 0}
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
        return {"passed": ok_rise and ok_own, "value": rises, "text": txt}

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
        se = cand.fit.se[idx]
        # a zero standard error means an undetermined direction (e.g. stuck at a bound), not certainty
        z_max = float(np.max(np.where(se > 0, np.abs(x - null) / np.where(se > 0, se, 1.0), 0.0)))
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
                viable = {e: evals[e] for e in passing}  # the choice is among viable explanations
                stab = self.bootstrap(viable, cur, family)
                gates[best]["bootstrap"] = {"passed": stab >= cfg.bootstrap_min, "value": stab,
                                            "text": f"wins {100 * stab:.0f} % of {cfg.n_bootstrap} bootstrap resamples of conditions (needs {100 * cfg.bootstrap_min:g} %)"}
                for e in passing[1:]:
                    s_e = self.bootstrap(viable, cur, {e})
                    gates[e]["bootstrap"] = {"passed": s_e >= cfg.bootstrap_min, "value": s_e,
                                             "text": f"wins {100 * s_e:.0f} % of bootstrap resamples (the best candidate is {best})"}
                if stab >= cfg.bootstrap_min:
                    chosen = best
            joint = None
            if chosen is None and not passing and cfg.max_effects - len(cur.spec.named) >= 2:
                self._single_gates = gates
                joint = self._joint_step(cur, evals)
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
                if joint and joint["named"] and e in joint["named"]:
                    other = [x for x in joint["named"] if x != e][0]
                    ent["outcome"] = "named"
                    ent["why"] = (f"named jointly with {other}: the pair passed every gate together (alone: {ent['why']})")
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
            if joint:
                step_rec["joint"] = {k: v for k, v in joint.items() if k != "eval"}
                if joint["named"]:
                    step_rec["named"] = list(joint["named"])
            steps.append(step_rec)
            if joint and joint["named"]:
                new = joint["eval"]
            elif chosen is None or len(cur.spec.named) >= cfg.max_effects:
                break
            else:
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

    def _joint_step(self, cur: ModelEval, evals: dict):
        """When no single candidate passes: two effects may each explain a different part
        of the data, and either alone then worsens some channel through the shared soil
        parameters. Try the pairs among the (up to 3) candidates that passed the
        information criterion alone, not declared look-alikes of each other; the pair
        must pass every gate together (both parameters significant, the channel gate on
        the union of their own channels, bootstrap among the viable pairs)."""
        from itertools import combinations
        cfg, ds = self.cfg, self.ds
        # each member must pass every gate alone except the channel gate
        pool = [e for e in evals if all(v["passed"] for k, v in self._single_gates[e].items()
                                        if k not in ("channels", "bootstrap"))]
        pool = sorted(pool, key=lambda e: cur.ic - evals[e].ic, reverse=True)[:3]
        tried, pair_evals, pair_gates = [], {}, {}
        for a, b in combinations(pool, 2):
            if declared_lookalikes(a, b):
                continue
            spec_ab = cur.spec.with_effect(a, ds.groups).with_effect(b, ds.groups)
            x0 = spec_ab.embed(evals[a].spec, evals[a].fit.x)
            x1 = spec_ab.embed(evals[b].spec, evals[b].fit.x)
            mix = x0.copy()
            for j, p in enumerate(spec_ab.params):
                if p.effect == b:
                    mix[j] = x1[j]
            ev = self.evaluate(spec_ab, [mix])
            key = (a, b)
            pair_evals[key], pair_gates[key] = ev, self.gates(cur, ev, key)
            worst = max(ev.channel_error, key=ev.channel_error.get)
            pair_gates[key]["closes_the_gap"] = {
                "passed": ev.channel_error[worst] <= JOINT_CLOSURE, "value": ev.channel_error[worst],
                "text": f"worst out-of-fold channel {worst} at {ev.channel_error[worst]:.2f} x noise "
                        f"(a pair is named only if it explains the data to <= {JOINT_CLOSURE:g} x noise)"}
            tried.append(key)
        if not tried:
            return None
        passing = sorted([k for k in tried if all(v["passed"] for v in pair_gates[k].values())],
                         key=lambda k: pair_evals[k].error)
        named, stab = None, None
        if passing:
            best = passing[0]
            viable = {"+".join(k): pair_evals[k] for k in passing}
            stab = self.bootstrap(viable, cur, {"+".join(best)})
            pair_gates[best]["bootstrap"] = {"passed": stab >= cfg.bootstrap_min, "value": stab,
                                             "text": f"wins {100 * stab:.0f} % of bootstrap resamples (needs {100 * cfg.bootstrap_min:g} %)"}
            if stab >= cfg.bootstrap_min:
                named = best
        return {"named": named, "eval": pair_evals.get(named),
                "pairs": [{"effects": list(k), "out_of_fold_error": pair_evals[k].error,
                           "delta_ic": cur.ic - pair_evals[k].ic,
                           "gates": {g: {"passed": bool(v["passed"]), "text": v["text"]} for g, v in pair_gates[k].items()}}
                          for k in tried]}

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
