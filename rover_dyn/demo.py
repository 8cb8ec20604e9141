"""``rover-dyn demo``: the main job of ``make demo``.

Runs, in order, each into its own folder of ``--out``:

1. ``wheel/``       the seed's virtual single-wheel test bed (section IV, Fig. 6 maps);
2. ``wheel_cmu/``   the same law against the CMU smooth-wheel measurements (when the shared
                    data folder is present beside the repository);
3. ``steer/``       the seed's steering experiment (section V.C): all-wheel vs bicycle
                    model, 20° steering, 0.4 rad/s, 13 s on the lunar regolith simulant;
4. ``steer/replay.html``  a self-contained browser replay of that rollout (meshcat);
5. ``discrepancy/`` the discrepancy workflow on the real single-wheel data.

Each stage's result is listed in ``OUT/index.md``; a stage that fails is reported there and
makes the command exit non-zero, after the other stages have run (nothing finished is lost).
"""
from __future__ import annotations

import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def _stages(out: Path, data_dir: Path):
    from .cli import main

    stages = [
        ("single-wheel test bed (seed Fig. 6)", out / "wheel", lambda: main(["wheel", "--out", str(out / "wheel")])),
    ]
    cmu = data_dir / "cmu_3dterra_smooth.csv"
    if cmu.exists():
        stages.append(("test bed vs CMU smooth-wheel data", out / "wheel_cmu", lambda: main([
            "wheel", "--soil", "cmu-sand", "--wheel", "cmu-k10-smooth", "--measured", str(cmu),
            "--slips=-1,-0.7,-0.5,-0.2,0,0.2,0.5,0.7,0.9", "--slip-angles-deg", "0,15,30,45,60,75,90",
            "--out", str(out / "wheel_cmu")])))
    stages.append(("steering experiment: all-wheel vs bicycle (seed Fig. 12)", out / "steer", lambda: main([
        "steer", "--soil", "jfr2007", "--steer-deg", "20", "--wheel-speed-rad-s", "0.4",
        "--duration-s", "13", "--out", str(out / "steer")])))
    def replay():
        import numpy as np
        steer = out / "steer"
        # the bicycle model's path as (t, x, y, yaw) for the comparison trail
        table = np.genfromtxt(steer / "trajectory_bicycle.csv", delimiter=",", names=True)
        np.save(steer / "path_bicycle.npy", np.column_stack([table["t_s"], table["x_m"], table["y_m"], table["yaw_rad"]]))
        return main(["view", str(steer / "trajectory_all_wheel.npz"), "--html", str(steer / "replay.html"),
                     "--compare", str(steer / "path_bicycle.npy")])

    stages.append(("browser replay of the steering experiment", out / "steer" / "replay.html", replay))

    def discrepancy():
        from .discrepancy import demo as discrepancy_demo
        discrepancy_demo(out / "discrepancy", data_dir)
        return 0

    if data_dir.is_dir():
        stages.append(("discrepancy workflow on the real single-wheel data", out / "discrepancy", discrepancy))
    return stages


def run(out, data_dir=SHARED_DATA) -> int:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# rover_dyn demo outputs", ""]
    failed = 0
    for title, where, fn in _stages(out, Path(data_dir)):
        t0 = time.perf_counter()
        print(f"== {title}", flush=True)
        try:
            rc = fn()
        except Exception:  # a failing stage must not lose the others
            traceback.print_exc()
            rc = 1
        dt = time.perf_counter() - t0
        status = "ok" if rc == 0 else f"FAILED (exit {rc})"
        failed += rc != 0
        lines.append(f"- {title}: `{where.relative_to(out)}` — {status}, {dt:.1f} s")
        print(f"   {status} in {dt:.1f} s -> {where}", flush=True)
    (out / "index.md").write_text("\n".join(lines) + "\n")
    print(f"demo: wrote {out}/index.md")
    return 1 if failed else 0


def register_cli(sub) -> None:
    p = sub.add_parser("demo", help="the main job: test bed, steering experiment, replay, discrepancy",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--data", default=str(SHARED_DATA), help="folder of the measured data (default: ../shared/data)")
    p.set_defaults(func=lambda args: run(args.out, args.data))
