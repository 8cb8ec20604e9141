"""Reports of a diagnosis: ``report.json``, ``report.md``, ``residuals.png`` (residuals
before/after against slip, coloured by slip angle) and ``predicted_vs_measured.png``.

Everything is written into a temporary directory next to the target and renamed into
place at the end, so the target directory never holds a half-written report (an
existing report there is replaced only once the new one is complete).
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import RoverDynError
from .data import CHANNEL_UNITS


def _f(v, digits=3):
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def markdown(result: dict) -> str:
    L = []
    L.append(f"# Discrepancy report: {Path(result['data']).name}\n")
    L.append(f"**Conclusion:** {result['conclusion']}.\n")
    L.append(f"- Baseline effects: {', '.join(result['baseline_effects']) or '(none)'}")
    L.append(f"- Added effects (in order): {', '.join(result['added_effects']) or '(none)'}")
    if result["removed_by_backward_check"]:
        L.append(f"- Removed by the backward check: {', '.join(result['removed_by_backward_check'])}")
    L.append(f"- Rows: {result['n_rows']} ({result['n_train_rows']} for fitting and cross-validation, "
             f"{result['n_heldout_rows']} held out); {result['heldout_note']}")
    if result["flags"]:
        L.append(f"- Flags: {json.dumps(result['flags'])}")
    L.append("")
    L.append("## Held-out error per channel\n")
    L.append("| channel | noise | RMSE before | RMSE after | before / noise | after / noise | explained fraction |")
    L.append("|---|---|---|---|---|---|---|")
    for c in result["channels"]:
        L.append(f"| {c} | {_f(result['noise_estimate'][c])} | {_f(result['heldout_rmse_before'][c])} | "
                 f"{_f(result['heldout_rmse_after'][c])} | {_f(result['heldout_rmse_over_noise_before'][c])} | "
                 f"{_f(result['heldout_rmse_over_noise_after'][c])} | {_f(result['explained_fraction'][c])} |")
    L.append("\nExplained fraction = (MSE_before − MSE_after) / (MSE_before − σ²). Units: "
             + ", ".join(f"{c} [{u}]" for c, u in CHANNEL_UNITS.items() if c in result["channels"]) + ".\n")
    L.append("Noise: " + "; ".join(f"{c}: {m}" for c, m in result["noise_method"].items()) + ".\n")
    L.append("## Residuals of the calibrated baseline (training rows)\n")
    for c, t in result["residual_diagnostics_before"].items():
        L.append(f"- {t}")
    L.append("\n## Residuals of the final model (training rows)\n")
    for c, t in result["residual_diagnostics_after"].items():
        L.append(f"- {t}")
    L.append("\n## Named effects\n")
    eff = result["final_fit"]["effect_parameters"]
    if not eff:
        L.append("None.\n")
    for e, d in eff.items():
        vals = ", ".join(f"{k} = {v['value']:.4g} ± {v['se']:.2g}" for k, v in d["internal"].items())
        reg = ", ".join(f"{k} = {v:.4g}" for k, v in d["registry"].items())
        L.append(f"- **{e}**: {vals} (registry fields: {reg})")
    for t in result["ties"]:
        L.append(f"- Tie: {t['named']} ~ {t['tied_with']} (loss difference {t['loss_difference']:.3g}, "
                 f"SE {t['standard_error']:.3g}); to separate them: {t['separate_by']}")
    L.append("\n## Candidates (leaderboard)\n")
    L.append("| effect | step | score | p | identifiability | out-of-fold error | ΔBIC | outcome | why |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for d in result["candidates"]:
        L.append(f"| {d['name']} | {d['step']} | {_f(d['score'])} | {_f(d['score_p'], 2)} | {_f(d['identifiability'], 2)} | "
                 f"{_f(d['out_of_fold_error'])} | {_f(d['delta_ic'])} | {d['outcome']} | {d['why']} |")
    L.append("\n## Calibration\n")
    for label, fitd in (("baseline", result["baseline_fit"]), ("final", result["final_fit"])):
        soil = ", ".join(f"{k} = {v:.4g}" for k, v in fitd["soil_first_group"].items())
        L.append(f"- {label}: {soil}")
        ident = fitd["identifiability"]
        if ident["poorly_determined"]:
            L.append("  - poorly determined directions: " + "; ".join(
                f"{w['direction']} (relative singular value {w['relative_singular_value']:.1e})" for w in ident["poorly_determined"]))
        if ident["no_sensitivity"]:
            L.append("  - no sensitivity (fixed by the data): " + ", ".join(ident["no_sensitivity"]))
    L.append(f"- {result['baseline_fit']['identifiability']['merged_by_construction']}")
    if result["data_notes"]:
        L.append("\n## Data notes\n")
        L += [f"- {n}" for n in result["data_notes"]]
    L.append("\n![residuals](residuals.png)\n\n![predicted vs measured](predicted_vs_measured.png)\n")
    return "\n".join(L)


def plots(internals: dict, folder: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = internals["selector"]
    ds = sel.ds
    rows = np.arange(len(ds))
    models = {"before (calibrated baseline)": internals["baseline"], "after (final model)": internals["final"]}
    preds = {k: sel.pred.predict(m.spec, m.fit.x, rows)[0] for k, m in models.items()}
    test = np.zeros(len(ds), dtype=bool)
    test[sel.test] = True
    chans = list(ds.channels)
    beta_deg = np.degrees(np.abs(ds.beta))
    fig, axes = plt.subplots(len(chans), 2, figsize=(10, 2.6 * len(chans)), squeeze=False, sharex=True, sharey="row")
    fig.suptitle("residuals (measured − model) / noise σ; grey band: ±1σ")
    for i, c in enumerate(chans):
        for j, (label, p) in enumerate(preds.items()):
            ax = axes[i, j]
            z = (ds.y[c] - p[c]) / ds.sigma_row[c]
            sc = ax.scatter(ds.slip[~test], z[~test], c=beta_deg[~test], s=14, cmap="viridis",
                            vmin=beta_deg.min(), vmax=max(beta_deg.max(), 1e-9), label="fit/CV")
            ax.scatter(ds.slip[test], z[test], c=beta_deg[test], s=40, marker="x", cmap="viridis",
                       vmin=beta_deg.min(), vmax=max(beta_deg.max(), 1e-9), label="held out")
            ax.axhspan(-1, 1, color="0.9", zorder=0)
            ax.axhline(0, color="k", lw=0.5)
            if j == 0:
                ax.set_ylabel(c)
            if i == 0:
                ax.set_title(label)
                ax.legend(fontsize=7, loc="best")
            if i == len(chans) - 1:
                ax.set_xlabel("slip s [-]")
    fig.colorbar(sc, ax=axes, label="|slip angle| [deg]", shrink=0.6)
    fig.savefig(folder / "residuals.png", dpi=90)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(chans), figsize=(3.6 * len(chans), 3.6), squeeze=False)
    for i, c in enumerate(chans):
        ax = axes[0, i]
        y = ds.y[c]
        for (label, p), col in zip(preds.items(), ("tab:red", "tab:blue")):
            ax.scatter(y, p[c], s=10, color=col, alpha=0.7, label=label.split(" ")[0])
        ok = np.isfinite(y)
        if ok.any():
            lo, hi = np.nanmin(y), np.nanmax(y)
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xlabel(f"measured {c}")
        ax.set_ylabel(f"model {c}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(folder / "predicted_vs_measured.png", dpi=90)
    plt.close(fig)


def write_atomically(out_dir, write) -> Path:
    """Call ``write(tmp_dir)`` on a fresh temporary directory next to ``out_dir``, then
    rename it to ``out_dir`` (replacing an existing one only once the new one is complete).
    On any error the temporary directory is removed and ``out_dir`` is left untouched."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RoverDynError(f"--out {out}: exists and is not a directory")
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    try:
        write(tmp)
        if out.exists():
            old = parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def write_reports(result: dict, internals: dict | None, out_dir) -> Path:
    """Write the report files into ``out_dir`` atomically (temp dir + rename)."""
    def write(tmp):
        (tmp / "report.json").write_text(json.dumps(result, indent=2, allow_nan=False))
        (tmp / "report.md").write_text(markdown(result))
        if internals is not None:
            plots(internals, tmp)
    return write_atomically(out_dir, write)
