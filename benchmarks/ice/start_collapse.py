"""How far a start pile moves when it is only settled (no freeze-thaw) at a scene's contact.

    python benchmarks/ice/start_collapse.py [--resettle] SCENE.toml PILE.npz [PILE.npz ...]

``--resettle``: settle as ``freeze_thaw.pile_resettle`` does (the pour's
resettle: prep.check_every chunks to prep.ke_threshold) instead of the
settle after a thaw.

Each pile (grains only) is settled with the scene's contact law exactly as the
settle after a thaw is (`ftlab.sim.freeze_thaw.settle`: chunks of settle_chunk
steps until KE < settle_ke m g d, cap settle_max_steps); printed: eta_bulk
before and after (the protocol's measurement), the steps, and whether it
ended static. A pile poured and resettled at another contact (e.g. rolling
resistance 0.05) and cycled at this one moves in its first settle by this
much even without any ice.
"""
import sys
import time

import numpy as np


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    pour_like = "--resettle" in argv
    argv = [a for a in argv if a != "--resettle"]
    if len(argv) < 2:
        print(__doc__)
        return 2
    import tomllib
    from pathlib import Path

    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.engine import Engine
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import load_scene
    from ftlab.provenance import cpu_model

    scene = load_scene(argv[0])
    cfg = FT.FreezeThawConfig.from_table(tomllib.loads(Path(argv[0]).read_text())["freeze_thaw"])
    print(f"# {argv[0]}: mu {scene.contact.friction}, mu_r {scene.contact.rolling_friction}; CPU {cpu_model()}")
    print("pile | eta_bulk before | after | change | settle steps | static | CPU s")
    out = []
    for p in argv[1:]:
        st, _ = load_snapshot(p)
        st = st.select(st.kind == 0)
        row0, _ = FT.measure(st, scene, cfg)
        c = time.process_time()
        if pour_like:
            from ftlab.sim.pile import ke_per_grain

            st1, steps = FT.resettle_pile(st, scene, threads=1)
            eng = Engine(st1, scene.engine_params(), threads=1)
            static = ke_per_grain(eng, scene) < scene.prep.ke_threshold
        else:
            eng = Engine(st, scene.engine_params(), threads=1)
            steps, static, _ = FT.settle(eng, scene, cfg, st.n)
        row1, _ = FT.measure(eng.state, scene, cfg)
        dv = row1["eta_bulk"] - row0["eta_bulk"]
        out.append(dv)
        print(f"{p} | {row0['eta_bulk']:.4f} | {row1['eta_bulk']:.4f} | {dv:+.4f} | {steps} | {static} | "
              f"{time.process_time() - c:.0f}", flush=True)
    print(f"mean change {np.mean(out):+.4f}, sd {np.std(out, ddof=1) if len(out) > 1 else float('nan'):.4f}, n {len(out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
