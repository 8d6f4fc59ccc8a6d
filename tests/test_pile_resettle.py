"""`freeze_thaw.pile_resettle` (`ftlab.sim.freeze_thaw.resettle_pile`): a given pile
settled at the scene's contact before cycle 0, as a pour's resettle does."""
import sys
from dataclasses import replace
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_ensemble import TINY  # noqa: E402

pytestmark = pytest.mark.usefixtures("raise_on_fp")


def _ke_mgd(st, scene):
    e = 0.5 * (st.mass * (st.vel ** 2).sum(1)).sum() + 0.5 * (st.inertia * (st.omega ** 2).sum(1)).sum()
    return e / (st.n * scene.grain_mass * scene.gravity.g * scene.grains.diameter)


def test_resettle_at_a_lower_friction_ends_static_and_lower(tmp_path):
    # a pile poured at mu 1.0 (the scene's own friction: no resettle in the pour), then
    # resettled at mu 0.1: it ends static by the pour's criterion (KE per grain computed
    # here from the state), and its centre of mass cannot rise by more than its kinetic
    # energy at the start allows (energy conservation with dissipation: a settle only
    # turns potential energy into heat)
    from ftlab.sim.freeze_thaw import resettle_pile
    from ftlab.sim.pile import make_pile
    from ftlab.sim.scene import load_scene

    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(name="tiny", seed=3, prep_friction=1.0).replace("friction = 0.5", "friction = 1.0"))
    scene = load_scene(path)
    pile = make_pile(scene)
    m = pile.mass
    z0 = float((m * pile.pos[:, 2]).sum() / m.sum())
    ke0 = _ke_mgd(pile, scene) * scene.grains.diameter  # per grain, in m g (metres of height)
    slippery = replace(scene, contact=replace(scene.contact, friction=0.1))
    st, steps = resettle_pile(pile, slippery, threads=1)
    assert steps > 0 and steps % scene.prep.check_every == 0
    assert _ke_mgd(st, slippery) < scene.prep.ke_threshold
    z1 = float((st.mass * st.pos[:, 2]).sum() / st.mass.sum())
    assert z1 <= z0 + ke0 + 1e-12
    assert z1 < z0  # at a tenth of the friction the pile does rearrange
