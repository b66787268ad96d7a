import numpy as np
import pytest

from coil.robots import get_robot
from coil.robots.morphology import MorphologySpace

SPACE = MorphologySpace(("a", "b"), (1.0, 2.0), (0.0, 1.0), (2.0, 3.0), ("m", "m"))


def test_validate_accepts_in_bounds():
    np.testing.assert_array_equal(SPACE.validate([0.0, 3.0]), [0.0, 3.0])


@pytest.mark.parametrize(
    ("xi", "fragment"),
    [
        ([1.0], "shape (1,)"),
        ([1.0, 2.0, 3.0], "shape (3,)"),
        ([np.nan, 2.0], "'a' is nan"),
        ([1.0, np.inf], "'b' is inf"),
        ([2.5, 2.0], "'a' = 2.5 is outside its bounds [0.0, 2.0]"),
        ([1.0, 0.5], "'b' = 0.5 is outside its bounds [1.0, 3.0]"),
    ],
)
def test_validate_rejects(xi, fragment):
    with pytest.raises(ValueError, match=None) as err:
        SPACE.validate(xi)
    assert fragment in str(err.value)


def test_bad_space_definition():
    with pytest.raises(ValueError, match="default of 'a'"):
        MorphologySpace(("a",), (5.0,), (0.0,), (1.0,), ("m",))


def test_unit_cube_round_trip():
    rng = np.random.default_rng(0)
    xi = SPACE.sample(rng)
    np.testing.assert_allclose(SPACE.from_unit(SPACE.to_unit(xi)), xi)


@pytest.mark.parametrize("name", ["cheetah3", "cheetah2"])
def test_cheetah_bounds_rule(name):
    space = get_robot(name).space
    np.testing.assert_allclose(space.lower, 1e-6)
    np.testing.assert_allclose(space.upper, 2 * np.array(space.defaults))
    assert set(space.units) == {"m"}


def test_unknown_robot():
    with pytest.raises(ValueError, match="expected one of"):
        get_robot("octopus")
