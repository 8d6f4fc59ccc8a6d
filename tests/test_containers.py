"""The one container type: scene table <-> Container <-> engine walls, the
structure's factories, validation, frozen equality."""
import dataclasses
import math
import tomllib

import numpy as np
import pytest

from ftlab.containers import Container
from ftlab.errors import InputError
from ftlab.sim.scene import load_scene, scene_from_dict

# the [container] defaults of docs/scenes.md, written out by hand
TABLE_DEFAULTS = {"kind": "cylinder", "diameter": 0.010, "bottom": True, "lid_height": 0.0,
                  "size": [0.01, 0.01, 0.01], "periodic": [True, True, False]}


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def test_shipped_scenes_write_their_container_table_back(repo_dir):
    # Reference: the file's [container] keys over the documented defaults;
    # the Container in between is the tube of half the diameter, floor at 0.
    for path in sorted((repo_dir / "scenes").glob("*.toml")):
        raw = tomllib.loads(path.read_text())["container"]
        sc = load_scene(path)
        assert isinstance(sc.container, Container) and sc.container.kind == "cylinder"
        assert sc.container.radius == raw["diameter"] / 2 and sc.container.bottom == 0.0
        written = tomllib.loads(sc.to_toml())["container"]
        assert written == {**TABLE_DEFAULTS, **raw}, path.name


# (table, planes (n, c) with inside n.x >= c, cylinder radius, box, periodic), written out
# by hand from docs/scenes.md: a floor at z = 0, a lid at lid_height, box walls at 0 and size
CASES = [
    ({"diameter": 0.006}, [[0, 0, 1, 0.0]], 0.003, [0, 0, 0], [0, 0, 0]),
    ({"diameter": 0.008, "lid_height": 0.02}, [[0, 0, 1, 0.0], [0, 0, -1, -0.02]], 0.004, [0, 0, 0], [0, 0, 0]),
    ({"diameter": 0.008, "bottom": False}, np.zeros((0, 4)), 0.004, [0, 0, 0], [0, 0, 0]),
    ({"kind": "box", "size": [0.004, 0.005, 0.03], "lid_height": 0.02},
     [[0, 0, 1, 0.0], [0, 0, -1, -0.02]], 0.0, [0.004, 0.005, 0.03], [1, 1, 0]),
    ({"kind": "box", "size": [0.004, 0.005, 0.03], "periodic": [False, True, False], "bottom": False},
     [[1, 0, 0, 0.0], [-1, 0, 0, -0.004], [0, 0, 1, 0.0], [0, 0, -1, -0.03]], 0.0, [0.004, 0.005, 0.03], [0, 1, 0]),
]


@pytest.mark.parametrize("table, planes, cyl_r, box, per", CASES)
def test_table_gives_the_engine_the_walls_it_describes(table, planes, cyl_r, box, per):
    sc = scene_from_dict({"container": table, "grains": {"count": 10, "diameter": 0.001}}, "t")
    p = sc.engine_params()
    assert p.container is sc.container
    np.testing.assert_array_equal(p.container.planes(), np.asarray(planes, float).reshape(-1, 4))
    assert p.container.n_walls == len(planes) + 1 and p.container.cyl_r == cyl_r
    np.testing.assert_array_equal(p.container.box_array(), box)
    np.testing.assert_array_equal(p.container.periodic_array(), per)
    # and back: the written table loads into the same container
    again = scene_from_dict(tomllib.loads(sc.to_toml()), "again")
    assert again.container == sc.container and again.to_toml() == sc.to_toml()


def test_structure_factories_return_the_container_with_analytic_volumes():
    from ftlab.structure import Cylinder, PeriodicBox

    c = Cylinder(2.0, 1.0, 5.0, center=(3, 4))
    assert c == Container.cylinder(2.0, bottom=1.0, lid=5.0, center=(3.0, 4.0))
    assert c.volume() == pytest.approx(math.pi * 2.0**2 * 4.0, rel=1e-15)        # pi R^2 h
    assert c.volume(z_top=3.0) == pytest.approx(math.pi * 2.0**2 * 2.0, rel=1e-15)
    with pytest.raises(InputError, match="open"):
        Cylinder(2.0).volume()
    b = PeriodicBox((-5, -5, 0), (0, 1, 8), periodic=(True, True, False))
    assert b.kind == "box" and b.periodic == (True, True, False)
    np.testing.assert_array_equal(b.lengths, [5.0, 6.0, 8.0])
    assert b.volume() == 5.0 * 6.0 * 8.0 and PeriodicBox((0, 0, 0), (1, 1, 1)).periodic == (True,) * 3


def _params(container):
    from ftlab.sim.params import Params

    return Params.make(container=container, dt=1e-5, skin=1e-4)


@pytest.mark.parametrize("container, field", [(Container.cylinder(0.005, center=(0.001, 0.0)), "center"),
                                              (Container.box((-0.01, 0, 0), (0.01, 0.01, 0.01)), "lo")])
def test_engine_refuses_a_container_off_the_origin(container, field):
    # the kernels take the tube's axis as the z axis and the box from 0:
    # anything else would be silently wrong, so it is refused, naming the field
    with pytest.raises(InputError, match=rf"^container: {field} = ") as e:
        _params(container)
    assert "\n" not in str(e.value)
    _params(dataclasses.replace(container, **{field: (0.0,) * len(getattr(container, field))}))


@pytest.mark.parametrize("make, match", [
    (lambda: Container.cylinder(0.0), "radius must be a positive finite length"),
    (lambda: Container.cylinder(float("nan")), "radius must be a positive finite length"),
    (lambda: Container.cylinder(1.0, bottom=2.0, lid=1.0), r"lid \(1.0\) must be above bottom \(2.0\)"),
    (lambda: Container.cylinder(1.0, center=(0, 0, 0)), r"center must be \(x, y\)"),
    (lambda: Container.box((0, 0, 0), (1, 0, 1)), "need hi > lo on every axis"),
    (lambda: Container.box((0, 0), (1, 1)), "lo must be a 3-vector"),
    (lambda: Container.box((0, 0, 0), (1, 1, 1), periodic=(True, False)), "periodic must be 3 flags"),
    (lambda: Container("sphere"), "kind 'sphere', expected 'cylinder', 'box' or 'none'"),
    (lambda: Container("box", radius=1.0, hi=(1, 1, 1)), "radius does not apply to kind 'box'"),
])
def test_bad_containers_are_refused_in_one_line(make, match):
    with pytest.raises(InputError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


def test_frozen_equal_and_hashable():
    a = Container.cylinder(0.005, lid=0.02)
    b = Container("cylinder", radius=0.005, bottom=0, lid=0.02)
    assert a == b and hash(a) == hash(b) and len({a, b, Container.free()}) == 2
    assert a != Container.cylinder(0.005) and Container.free() == Container("none")
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.radius = 1.0
    for c in (a, Container.box((0, 0, 0), (1, 2, 3), periodic=(1, 0, 0)), Container.free()):
        assert eval(repr(c), {"Container": Container}) == c   # the repr is the constructor call
