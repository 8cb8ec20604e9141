"""Shared pytest fixtures.

Browser fixtures (owner: viz): a real headless Debian ``chromium``, driven over the
DevTools protocol on a pipe (``--remote-debugging-pipe``: no port is opened). Chromium comes
from the Debian package only: when /usr/bin/chromium is missing and we are root, the
session set-up runs ``apt-get update`` and ``apt-get install -y chromium``; never a
browser download.
"""
from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"

# Flags: headless, no network services of its own, software WebGL (SwiftShader) so that
# meshcat's canvas renders without a GPU.
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--disable-default-apps", "--mute-audio", "--hide-scrollbars",
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]


def _install_chromium() -> str | None:
    """Return the path of a chromium binary, installing Debian's package if we may."""
    found = CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium")
    if found:
        return found
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        return None
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.run(["apt-get", "update"], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=900)
    subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "chromium"],
                   check=True, env=env, stdout=subprocess.DEVNULL, timeout=1800)
    return CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium")


@pytest.fixture(scope="session")
def chromium_path() -> str:
    path = _install_chromium()
    if path is None:
        pytest.skip("chromium is missing and cannot be installed here (needs root and "
                    "apt-get): run `apt-get install -y chromium`")
    return path


class BrowserError(RuntimeError):
    pass


class Browser:
    """One headless chromium, one page, driven over the DevTools protocol on a pipe.

    ``open(url)``, ``evaluate(js)``, ``wait_for(js)``, ``screenshot() -> (H, W, 3) uint8``.
    """

    def __init__(self, binary: str, profile: Path, size=(800, 600)):
        to_child_r, self._w = os.pipe()
        self._r, from_child_w = os.pipe()

        def wire():  # the child reads commands on fd 3 and answers on fd 4
            a, b = os.dup(to_child_r), os.dup(from_child_w)  # (in case either is 3 or 4)
            os.dup2(a, 3)  # dup2 makes them inheritable; everything else of ours is not
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, "--remote-debugging-pipe", f"--user-data-dir={profile}",
             f"--window-size={size[0]},{size[1]}", "about:blank"],
            preexec_fn=wire, close_fds=False,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._id = 0
        self.size = size
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=size[0],
                  height=size[1], deviceScaleFactor=1, mobile=False)

    # protocol -------------------------------------------------------------------------
    def call(self, method, session=False, timeout=60.0, **params):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" not in self._buf:
                if time.monotonic() > deadline:
                    raise BrowserError(f"no answer to {method} within {timeout} s")
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise BrowserError(f"chromium exited (rc={self.proc.poll()}) during {method}")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def open(self, url: str, timeout: float = 30.0):
        """Navigate to ``url`` and wait until the document has loaded."""
        self.call("Page.navigate", session=True, url=url)
        self.wait_for(f"document.readyState === 'complete' && location.href === {json.dumps(url)}",
                      timeout=timeout)

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", session=True, expression=expression,
                           returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise BrowserError(f"JS error in {expression[:80]!r}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0, poll: float = 0.1):
        """Wait until ``expression`` is truthy; return its value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                value = self.evaluate(expression)
            except BrowserError:
                value = None
            if value:
                return value
            time.sleep(poll)
        raise BrowserError(f"timed out after {timeout} s waiting for {expression!r}")

    def screenshot(self, retries: int = 20) -> np.ndarray:
        from PIL import Image
        for attempt in range(retries):
            try:  # right after a navigation the page may still be swapping renderers
                data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
                break
            except BrowserError as exc:
                if "Not attached" not in str(exc) or attempt == retries - 1:
                    raise
                time.sleep(0.1)
        with Image.open(io.BytesIO(base64.b64decode(data))) as im:
            return np.asarray(im.convert("RGB"))

    def close(self):
        try:
            self.call("Browser.close", timeout=5)
        except (BrowserError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass


@pytest.fixture(scope="session")
def browser(chromium_path, tmp_path_factory):
    b = Browser(chromium_path, tmp_path_factory.mktemp("chromium-profile"))
    yield b
    b.close()


# --------------------------------------------------------------------------------------
# Trajectories for the viewer tests (owner: viz)
# --------------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parent.parent
ROVER4_URDF = REPO / "urdf" / "rover4.urdf"


def synthetic_rover4_trajectory(duration=13.0, dt=1e-3, radius=3.0, speed=0.4):
    """A rover4 Trajectory driving a circle of ``radius`` [m] at ``speed`` [m/s]: kinematic
    (not a rollout), with wheel centres from Pinocchio's kinematics, a vertical load of
    ~86 N per wheel, slip sweeping 0..1 and sinkage around 10 mm."""
    import pinocchio as pin
    from rover_dyn.trajectory import Trajectory

    model = pin.buildModelFromUrdf(str(ROVER4_URDF), pin.JointModelFreeFlyer())
    data = model.createData()
    t = np.arange(0.0, duration + dt / 2, dt)
    n = t.size
    q = np.tile(pin.neutral(model), (n, 1))
    yaw = speed * t / radius
    q[:, 0], q[:, 1], q[:, 2] = radius * np.sin(yaw), radius * (1 - np.cos(yaw)), 0.16
    q[:, 5], q[:, 6] = np.sin(yaw / 2), np.cos(yaw / 2)
    wheels = ("front_left", "front_right", "rear_left", "rear_right")
    for w in wheels:
        iq = model.joints[model.getJointId(f"{w}_drive_joint")].idx_q
        spin = speed * t / 0.09
        q[:, iq], q[:, iq + 1] = np.cos(spin), np.sin(spin)
        q[:, model.joints[model.getJointId(f"{w}_steer_joint")].idx_q] = 0.1 if w.startswith("front") else -0.1
    frames = [model.getFrameId(f"{w}_wheel") for w in wheels]
    centre = np.empty((n, len(wheels), 3))
    for k in range(n):
        pin.framesForwardKinematics(model, data, q[k])
        for j, f in enumerate(frames):
            centre[k, j] = data.oMf[f].translation
    wrench = np.zeros((n, len(wheels), 6))
    wrench[:, :, 2] = 86.0 + 10.0 * np.sin(t)[:, None] * np.array([1, -1, 1, -1])
    wrench[:, :, 0] = 5.0 * np.cos(t)[:, None]
    slip = np.tile(0.5 + 0.5 * np.sin(0.5 * t)[:, None], (1, len(wheels)))
    sinkage = np.full((n, len(wheels)), 0.01) + 0.005 * np.sin(t)[:, None]
    return Trajectory(t=t, q=q, v=np.zeros((n, model.nv)), wheel_names=wheels, slip=slip,
                      slip_angle=np.zeros((n, len(wheels))), sinkage=sinkage, wrench=wrench,
                      wheel_center=centre, meta={"urdf": "urdf/rover4.urdf", "name": "synthetic circle",
                                                 "terrain": {"kind": "flat", "z0": 0.0}})


@pytest.fixture(scope="session")
def viz_trajectory():
    """13 s at dt = 1 ms (13 001 samples) of rover4 on a circle."""
    return synthetic_rover4_trajectory()


@pytest.fixture(scope="session")
def viz_short_trajectory():
    return synthetic_rover4_trajectory(duration=2.0, dt=5e-3)


# Measured data (owner: contact model): ../shared/data beside the repo, never copied here.
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"measured data not found at {SHARED_DATA} (the shared folder sits beside the repo)")
    return SHARED_DATA


def sweep_rows_now(out, worker=None) -> int:
    """Rows recorded so far in a sweep's database, optionally by one worker (read-only; 0
    before it exists)."""
    import sqlite3
    path = Path(out) / "sweep.sqlite"
    if not path.exists():
        return 0
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
        try:
            if worker is None:
                return conn.execute("SELECT count(*) FROM runs").fetchone()[0]
            return conn.execute("SELECT count(*) FROM runs WHERE worker = ?", (worker,)).fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:  # tables not created yet
        return 0
