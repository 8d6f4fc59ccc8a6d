from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: every input the tests read ships in the repository (tests/data/README.md)
DATA = REPO / "tests" / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO


def collapsed_lattice_pile(scene, n, tube_radius):
    """A small settled pile for protocol tests: ``n`` grains of 1 mm on a
    jittered simple-cubic lattice (no overlap by construction) collapse
    under gravity in the scene's tube and settle to KE < 1e-5 m g d
    (cheaper than a pour; the pile is random after the collapse)."""
    import numpy as np

    from ftlab.sim.engine import Engine
    from ftlab.sim.state import State

    a, R = 0.5e-3, tube_radius
    s = 1.04 * 2 * a
    g = np.arange(-R, R, s) + 0.5 * s
    X, Y, Z = np.meshgrid(g, g, a * 1.02 + s * np.arange(40), indexing="ij")
    P = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    P = P[np.hypot(P[:, 0], P[:, 1]) < R - 1.03 * a]
    P = P[np.lexsort((P[:, 1], P[:, 0], P[:, 2]))][:n]
    P += np.random.default_rng(5).uniform(-0.015, 0.015, P.shape) * 2 * a
    st = State.spheres(P, a, 2500.0, seed=3)
    eng = Engine(st, scene.engine_params(), threads=1)
    for _ in range(30):
        eng.run(2500)
        if eng.kinetic_energy() / (st.n * scene.grain_mass * 9.81 * 2 * a) < 1e-5:
            break
    return eng.state


@pytest.fixture
def raise_on_fp():
    """Floating-point trouble (overflow, invalid, divide by zero) raises in the
    test that uses it, and numpy's settings are restored after it: a module
    that wants it says ``pytestmark = pytest.mark.usefixtures("raise_on_fp")``
    (a module-level ``np.seterr`` would leak into every test that runs later)."""
    import numpy as np

    old = np.seterr(all="raise")
    yield
    np.seterr(**old)
