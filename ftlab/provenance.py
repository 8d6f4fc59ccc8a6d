"""Run provenance: versions, host, seeds, checksums; atomic writes."""
from __future__ import annotations

import hashlib
import json
import os
import platform
import socket
import sys
import tempfile
from pathlib import Path


def versions() -> dict:
    """Versions of ftlab, Python and the scientific stack it uses."""
    import ftlab

    out = {"ftlab": ftlab.__version__, "python": sys.version.split()[0]}
    for mod in ("numpy", "scipy", "numba", "lmfit", "cv2", "pandas", "matplotlib"):
        try:
            m = __import__(mod)
            out[mod if mod != "cv2" else "opencv"] = getattr(m, "__version__", "?")
        except ImportError:  # pragma: no cover - all are dependencies
            out[mod] = None
    return out


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def host() -> dict:
    """Host name, platform string, CPU model and CPU count of this machine, and the CPU numba
    compiles the kernels for (its round-off is part of what a trajectory is: see `numba_target`)."""
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "numba_target": numba_target(),
        "numpy_simd": numpy_simd(),
    }


def numpy_simd() -> dict:
    """What numpy's run-time SIMD dispatch may use here: whether the CPU has AVX-512 and the
    targets switched off by ``NPY_DISABLE_CPU_FEATURES``. numpy picks its loops (its array powers,
    for one) by the CPU it runs on, and their last bits may differ between AVX2 and AVX-512; a
    freeze–thaw trajectory one round-off apart is another realisation (docs/reproduction.md,
    "The same numbers on another machine")."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as f
    except ImportError:  # pragma: no cover - numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_features__ as f
        except ImportError:
            f = {}
    return {"avx512f": bool(f.get("AVX512F", False)),
            "disabled": os.environ.get("NPY_DISABLE_CPU_FEATURES") or None}


def numba_target() -> dict:
    """The CPU name numba compiles for (``NUMBA_CPU_NAME``, else LLVM's name of this host, e.g.
    "znver3") and whether it was set by hand; the same code compiled for another CPU may round
    differently where fast-math lets LLVM reorder sums, and one round-off apart a chaotic
    trajectory is another realisation."""
    try:
        import llvmlite.binding as llvm
        import numba

        name = numba.config.CPU_NAME or llvm.get_host_cpu_name()
        return {"cpu_name": name, "set": bool(numba.config.CPU_NAME),
                "features": numba.config.CPU_FEATURES or None}
    except Exception:  # pragma: no cover - numba is a dependency; never fail a run's record on it
        return {"cpu_name": "unknown", "set": False, "features": None}


def sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of the file at ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def umask() -> int:
    """The process's file-mode creation mask (e.g. 0o022), read without
    changing it where the system tells it (/proc on Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)  # no /proc: set and restore (not thread-safe, brief)
    os.umask(old)
    return old


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary file and rename, so a killed
    process leaves either the old file or the new one, never half of one.

    The file ends with the mode a plain ``open(path, "w")`` would give
    (0o666 less the umask: 0644 under umask 022), not mkstemp's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), 0o666 & ~umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """`atomic_write_bytes` of ``text`` encoded as UTF-8."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON (NumPy scalars/arrays and paths converted), atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(o):
    import numpy as np

    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
