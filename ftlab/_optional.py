"""Optional dependencies (the extras ``ftlab[cluster]``, ``ftlab[voro]``):
import them where they are used, with one line saying how to install them."""
from __future__ import annotations

import importlib

from ftlab.errors import InputError

#: module -> the extra that installs it
EXTRAS = {"dask": "cluster", "distributed": "cluster", "pyvoro2": "voro"}


def require(module: str, purpose: str):
    """Import and return ``module``, or raise InputError naming ``purpose``
    and the ``pip install 'ftlab[EXTRA]'`` that provides it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        extra = EXTRAS.get(module.split(".")[0])
        how = f"pip install 'ftlab[{extra}]'" if extra else f"pip install {module.split('.')[0]}"
        raise InputError(f"{purpose} needs the optional package '{module.split('.')[0]}', "
                         f"which is not installed: {how}") from None
