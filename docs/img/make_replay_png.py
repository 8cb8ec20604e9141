"""Make docs/img/replay.png: a rover4 rollout turning on jfr2007 soil beside the bicycle
model's path, replayed by ``rover_dyn.viz.write_html`` and photographed in headless
chromium (the browser driver of the test suite, tests/conftest.py).

    python docs/img/make_replay_png.py [--wheel-speed-rad-s 2.0] [--steer-deg 20] [--at-s 10]

Needs /usr/bin/chromium (Debian: ``apt-get install -y chromium``).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "tests")]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steer-deg", type=float, default=20.0)
    p.add_argument("--wheel-speed-rad-s", type=float, default=2.0)
    p.add_argument("--duration-s", type=float, default=13.0)
    p.add_argument("--at-s", type=float, default=10.0, help="replay time of the picture [s]")
    p.add_argument("--size", default="960x540")
    p.add_argument("--out", default=str(REPO / "docs" / "img" / "replay.png"))
    args = p.parse_args(argv)

    from PIL import Image

    from conftest import CHROMIUM, Browser
    from rover_dyn import bicycle, viz
    from rover_dyn.rollout import Scenario, simulate

    traj = simulate(Scenario(urdf=str(REPO / "urdf" / "rover4.urdf"), steer_deg=args.steer_deg,
                             wheel_speed_rad_s=args.wheel_speed_rad_s, duration_s=args.duration_s))
    path = bicycle.simulate_linear(bicycle.bicycle_model(), math.radians(args.steer_deg), 0.0,
                                   wheel_speed=args.wheel_speed_rad_s, duration=args.duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        html = viz.write_html(traj, Path(tmp) / "replay.html", compare=path)
        w, h = (int(v) for v in args.size.split("x"))
        browser = Browser(CHROMIUM, Path(tmp) / "profile", size=(w, h))
        try:
            browser.open(html.as_uri())
            browser.wait_for("typeof viewer !== 'undefined' && viewer.animator.actions.length")
            browser.evaluate(f"viewer.animator.pause(); viewer.animator.seek({args.at_s}); true")
            time.sleep(0.5)
            Image.fromarray(browser.screenshot()).save(args.out)
        finally:
            browser.close()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
