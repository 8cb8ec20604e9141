"""Shared pytest fixtures.

Browser fixtures (owner: viz): a headless Debian ``chromium`` and a helper that takes a
screenshot of a page. Chromium comes from the Debian package only (``apt-get install -y
chromium``, done here when it is missing and we are root); never a browser download.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"


def _install_chromium() -> str | None:
    """Return the path of a chromium binary, installing Debian's package if we may."""
    found = shutil.which("chromium") or (CHROMIUM if os.path.exists(CHROMIUM) else None)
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
        pytest.skip("chromium missing and cannot be installed (need root and apt-get): "
                    "run `apt-get install -y chromium`")
    return path


class Browser:
    """Headless chromium taking screenshots; each call uses a fresh profile directory."""

    def __init__(self, binary: str, workdir: Path):
        self.binary = binary
        self.workdir = workdir
        self._n = 0

    def screenshot(self, url: str, size=(800, 600), budget_ms: int = 4000,
                   timeout_s: float = 60.0) -> np.ndarray:
        """Load ``url``, let it run ``budget_ms`` of virtual time, return the RGB image
        as a (H, W, 3) uint8 array."""
        from PIL import Image

        self._n += 1
        out = self.workdir / f"shot{self._n}.png"
        profile = self.workdir / f"profile{self._n}"
        cmd = [
            self.binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-extensions", "--disable-default-apps",
            "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            "--hide-scrollbars", "--mute-audio",
            f"--user-data-dir={profile}", f"--screenshot={out}",
            f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={budget_ms}",
            url,
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if not out.exists():
            raise RuntimeError(f"chromium wrote no screenshot (rc={proc.returncode}):\n"
                               f"{proc.stderr[-3000:]}")
        with Image.open(out) as im:
            return np.asarray(im.convert("RGB"))


@pytest.fixture(scope="session")
def browser(chromium_path, tmp_path_factory) -> Browser:
    return Browser(chromium_path, tmp_path_factory.mktemp("chromium"))
