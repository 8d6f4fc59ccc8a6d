"""Run a freeze–thaw scene with a few keys changed: the variant study's runner.

    python -m ftlab.sim.ft_study scenes/quick_loose.toml --out RUN \\
        --set freeze_thaw.dilation=1.10 --set freeze_thaw.pile='"P/pile.npz"' [--quiet]

Each ``--set TABLE.KEY=VALUE`` replaces one key; VALUE is a TOML literal
(numbers, true/false, quoted strings).  The variant scene is written to
``RUN.toml`` beside the run folder (so the run's ``scene.toml`` and this file
say exactly what ran), then :func:`ftlab.sim.freeze_thaw.run_protocol` runs
it (``--resume`` continues).  A relative ``freeze_thaw.pile`` is taken
relative to the current directory.
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

from ftlab.errors import InputError


def variant_scene(base: str | Path, sets: list[str]) -> dict:
    """The base scene's TOML dict with the ``TABLE.KEY=VALUE`` overrides applied."""
    data = tomllib.loads(Path(base).read_text(encoding="utf-8"))
    ft = data.get("freeze_thaw")
    if ft and ft.get("pile") and not Path(ft["pile"]).is_absolute():
        ft["pile"] = str((Path(base).parent / ft["pile"]).resolve())
    for s in sets:
        if "=" not in s or "." not in s.split("=", 1)[0]:
            raise InputError(f"--set {s!r}: expected TABLE.KEY=VALUE")
        path, val = s.split("=", 1)
        table, key = path.split(".", 1)
        try:
            v = tomllib.loads(f"v = {val}")["v"]
        except tomllib.TOMLDecodeError:
            raise InputError(f"--set {s!r}: VALUE must be a TOML literal (quote strings)") from None
        if table == "freeze_thaw" and key == "pile" and not Path(v).is_absolute():
            v = str(Path(v).resolve())
        data.setdefault(table, {})[key] = v
    return data


def main(argv=None) -> int:
    import tomli_w

    from ftlab.sim.freeze_thaw import run_protocol

    ap = argparse.ArgumentParser(description="run a freeze-thaw scene with keys changed")
    ap.add_argument("scene")
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        data = variant_scene(a.scene, a.set)
        out = Path(a.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        sc = out.with_name(out.name + ".toml")
        sc.write_text(tomli_w.dumps(data), encoding="utf-8")
        return int(run_protocol(sc, out, resume=a.resume, quiet=a.quiet))
    except InputError as exc:
        print(f"ftlab: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
