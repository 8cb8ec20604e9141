"""The end of a sweep: a summary table (printed and in ``summary.txt``), ``results.csv``,
and plots in ``plots/``: the metrics against each varied parameter
(``metrics_vs_<parameter>.png``, failed runs marked on the axis) and, when ``stuck`` is
recorded, the stuck / not-stuck envelope over the first two numeric parameters
(``stuck_envelope.png``). Every file is written to a temporary name and renamed.
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path


def summary_table(store, spec) -> str:
    """Counts by status and error type, and min / mean / max of each metric over the
    successful runs."""
    rows = store.rows()
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"sweep {spec.name!r}: {len(rows)}/{spec.n_runs} runs recorded, "
             f"{len(ok)} ok, {len(rows) - len(ok)} failed"]
    versions = Counter(r["version"] for r in rows)
    if len(versions) > 1:
        lines.append("  WARNING: runs computed by different code: "
                     + ", ".join(f"{v} ({n} runs)" for v, n in versions.most_common()))
    errors = Counter(r["error_type"] for r in rows if r["status"] != "ok")
    for name, count in errors.most_common():
        lines.append(f"  failed with {name}: {count}")
    width = max([len(m) for m in spec.metrics] + [6])
    lines.append(f"  {'metric':<{width}}  {'n':>5}  {'min':>12}  {'mean':>12}  {'max':>12}")
    for m in spec.metrics:
        values = [r[m] for r in ok if isinstance(r[m], (int, float)) and math.isfinite(r[m])]
        if values:
            lo, mean, hi = min(values), sum(values) / len(values), max(values)
            lines.append(f"  {m:<{width}}  {len(values):>5}  {lo:>12.6g}  {mean:>12.6g}  {hi:>12.6g}")
        else:
            lines.append(f"  {m:<{width}}  {0:>5}  {'-':>12}  {'-':>12}  {'-':>12}")
    return "\n".join(lines)


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _save(fig, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    tmp.replace(path)


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) for v in values)


def plot_metrics(store, spec, plot_dir: Path) -> list[Path]:
    """One PNG per numeric parameter, ``metrics_vs_<parameter>.png``: a panel per metric,
    the metric of every ok run against the parameter; failed runs as red crosses on the
    axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = store.rows()
    written = []
    for p in spec.parameter_names:
        if not rows or not _numeric([r[p] for r in rows]):
            continue
        ncols = min(3, len(spec.metrics))
        nrows = math.ceil(len(spec.metrics) / ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 3 * nrows), squeeze=False)
        bad = [r[p] for r in rows if r["status"] != "ok"]
        for ax, m in zip(axes.flat, spec.metrics):
            ok = [(r[p], r[m]) for r in rows if r["status"] == "ok"
                  and isinstance(r[m], (int, float)) and math.isfinite(r[m])]
            if ok:
                ax.plot([a for a, _ in ok], [b for _, b in ok], "o", ms=4, alpha=0.7)
            if bad:
                ax.plot(bad, [0.0] * len(bad), "x", color="tab:red", transform=ax.get_xaxis_transform(),
                        clip_on=False)
            ax.set_xlabel(p)
            ax.set_ylabel(m)
        for ax in list(axes.flat)[len(spec.metrics):]:
            ax.set_visible(False)
        fig.suptitle(f"{spec.name}: metrics against {p}" + (f" (x: {len(bad)} failed)" if bad else ""),
                     fontsize=10)
        fig.tight_layout()
        path = plot_dir / f"metrics_vs_{p.replace('.', '_')}.png"
        _save(fig, path)
        plt.close(fig)
        written.append(path)
    return written


def plot_stuck_envelope(store, spec, plot_dir: Path) -> Path | None:
    """The stuck / not-stuck envelope over the first two numeric varied parameters (one
    parameter: along a line): at each distinct point, the share of its successful runs
    that got stuck (colour, green 0 to red 1) and the counts "stuck/ok" (+ failed).
    Random parameters give one point per run. None without a ``stuck`` metric."""
    if "stuck" not in spec.metrics:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = store.rows()
    numeric = [p for p in spec.parameter_names if rows and _numeric([r[p] for r in rows])]
    if not numeric:
        return None
    px = numeric[0]
    py = numeric[1] if len(numeric) > 1 else None
    cells: dict[tuple, list] = {}
    for r in rows:
        cells.setdefault((r[px], r[py] if py else 0.0), []).append(r)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    xs, ys, shares = [], [], []
    for (x, y), group in cells.items():
        ok = [r for r in group if r["status"] == "ok" and r["stuck"] is not None]
        failed = len(group) - len(ok)
        if ok:
            xs.append(x)
            ys.append(y)
            shares.append(sum(r["stuck"] for r in ok) / len(ok))
        else:
            ax.scatter([x], [y], marker="x", c="grey", s=40)
        if len(group) > 1 or failed:
            label = f"{sum(r['stuck'] for r in ok):g}/{len(ok)}" + (f" +{failed}x" if failed else "")
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(0, 8), ha="center", fontsize=7)
    if xs:
        sc = ax.scatter(xs, ys, c=shares, cmap="RdYlGn_r", vmin=0.0, vmax=1.0, s=60, edgecolors="k",
                        linewidths=0.4)
        fig.colorbar(sc, ax=ax, label="share of runs stuck")
    ax.set_xlabel(px)
    ax.set_ylabel(py or "")
    if not py:
        ax.set_yticks([])
    ax.set_title(f"{spec.name}: stuck / not-stuck envelope (labels: stuck/ok, +failed)", fontsize=9)
    ax.margins(0.12)
    path = plot_dir / "stuck_envelope.png"
    _save(fig, path)
    plt.close(fig)
    return path


def write_all(store, spec, out_dir, summary=None, echo=print) -> dict:
    """Summary table (printed, and ``summary.txt``), ``results.csv`` and the plots."""
    out_dir = Path(out_dir)
    plot_dir = out_dir / "plots"
    plot_dir.mkdir(parents=True, exist_ok=True)
    text = summary_table(store, spec)
    if summary is not None:
        text += (f"\n  this call: {summary.ran} runs in {summary.wall_s:.1f} s "
                 f"({summary.runs_per_minute:.1f} runs/min, {summary.engine}); "
                 f"{summary.skipped} already recorded")
    _write_text(out_dir / "summary.txt", text + "\n")
    echo(text)
    csv_path = store.export_csv(out_dir / "results.csv")
    plots = plot_metrics(store, spec, plot_dir)
    envelope = plot_stuck_envelope(store, spec, plot_dir)
    echo(f"  results: {store.path}, {csv_path}, {len(plots) + bool(envelope)} plots in {plot_dir}")
    return {"csv": csv_path, "plots": plots, "envelope": envelope}
