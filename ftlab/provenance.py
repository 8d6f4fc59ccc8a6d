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


def host() -> dict:
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
    }


def sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary file and rename, so a killed
    process leaves either the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> None:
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
