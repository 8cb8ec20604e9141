"""Where numba keeps rover_dyn's compiled kernels: one directory per source tree.

numba's on-disk cache (``cache=True``) checks each function against its own source file
only. A kernel of one module that calls a jitted function of another is cached with the
callee compiled in, so after an edit, ``git pull`` or branch switch that changes the callee
alone, the caller's cache is stale and runs the *old* callee, silently (found 2026-12-15:
``system._implicit_linearization`` kept calling the soil Jacobian of the commit before, and
two regression tests failed in one checkout while passing in a fresh clone of the same
commit). So the cache directory is keyed by a hash of every ``.py`` file of the package
(paths and contents) and the Python version (numba's own index refuses a cache of another
numba version):
``$ROVER_DYN_CACHE/numba/<key>`` (default ``~/.cache/rover_dyn/numba/<key>``). Any change of
the package's source compiles afresh, once, in a new directory (about 6 MB each; old ones
are left for the user to remove, never deleted by rover_dyn). A ``NUMBA_CACHE_DIR`` set by
the user (outside that tree) is respected; one inherited from another rover_dyn tree (a
parent process of another checkout) is replaced. If the directory cannot be created,
numba's default (``__pycache__`` beside the sources) stays.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def cache_root() -> Path:
    """``$ROVER_DYN_CACHE/numba`` (default ``~/.cache/rover_dyn/numba``)."""
    return Path(os.environ.get("ROVER_DYN_CACHE", Path.home() / ".cache" / "rover_dyn")) / "numba"


def source_key(package_dir: Path) -> str:
    """Hash of every ``.py`` file under ``package_dir`` (relative path and bytes) and the Python
    version (16 hex digits)."""
    h = hashlib.sha1()
    for p in sorted(package_dir.rglob("*.py")):
        h.update(p.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
    h.update(sys.version.encode())
    return h.hexdigest()[:16]


def configure(package_dir: Path) -> Path | None:
    """Point numba's cache at this source tree's directory (module docstring); returns it, or
    None when the user's own ``NUMBA_CACHE_DIR`` is kept or the directory cannot be made."""
    root = cache_root()
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user and not Path(user).resolve().is_relative_to(root.resolve()):
        return None
    path = root / source_key(package_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before rover_dyn: its config has read the environment already
        numba.core.config.CACHE_DIR = str(path)
    return path


def njit_no_runtime(fn):
    """``numba.njit(cache=True)`` without numba's runtime (NRT), for a kernel that allocates
    nothing, and calls nothing that does (no new arrays, no slice assignments: numba copies
    the source of one): an array argument then costs ~30 ns to pass instead of ~60 ns (its
    reference-counted record), for the run loop's kernels called a few times per step
    (rover_dyn.dynamics measured it). A kernel that does allocate fails to compile."""
    import numba

    return numba.njit(cache=True, _nrt=False)(fn)  # type: ignore[call-overload]  # (_nrt: not in numba's stubs)
