import numpy as np
import pytest

from trajrisk.plans import Plan
from trajrisk.models import ground_robot
from trajrisk.systems import LinearGaussianSystem


def test_ground_robot_noise_grows_with_distance():
    plan = Plan.from_states([[0, 0], [0.1, 0], [0.1, 0.3], [0.1, 0.3]])
    sys_ = ground_robot(plan, Z=2e-3, V=1e-3)
    np.testing.assert_allclose(sys_.W[:, 0, 0], 2e-3 * np.array([0.1, 0.3, 0.0]))
    np.testing.assert_allclose(sys_.V, np.broadcast_to(1e-3 * np.eye(2), (3, 2, 2)))
    np.testing.assert_array_equal(sys_.A[1], np.eye(2))
    assert sys_.d == 2 and sys_.n == 2 and sys_.T == 3


def _ti(**over):
    args = dict(A=np.eye(2), B=np.eye(2), C=np.eye(2), W=1e-3, V=1e-3, position=np.eye(2), T=4)
    args.update(over)
    return LinearGaussianSystem.time_invariant(**args)


@pytest.mark.parametrize(
    "over, message",
    [
        (dict(B=np.ones((3, 2))), "B: expected 2 rows"),
        (dict(C=np.ones((2, 3))), "C: expected 2 columns"),
        (dict(W=np.array([[1.0, 0.5], [0.0, 1.0]])), r"W\[0\]: not symmetric"),
        (dict(W=np.diag([1.0, -1.0])), r"W\[0\]: not positive semidefinite"),
        (dict(V=np.diag([1.0, -1e-3])), r"V\[0\]: not positive semidefinite"),
        (dict(V=np.ones((3, 3))), "V: expected shape"),
        (dict(A=np.array([[1.0, np.nan], [0, 1]])), "A: contains NaN or inf"),
        (dict(position=np.ones((2, 3))), "position: expected shape"),
        (dict(T=0), "T: must be a positive integer"),
    ],
)
def test_bad_systems(over, message):
    with pytest.raises(ValueError, match=message):
        _ti(**over)


def test_ground_robot_bad_noise():
    plan = Plan.from_states([[0, 0], [1, 0]])
    with pytest.raises(ValueError, match="Z: expected a scalar or a 2x2 matrix"):
        ground_robot(plan, Z=np.eye(3))
    with pytest.raises(ValueError, match="not positive semidefinite"):
        ground_robot(plan, Z=-1.0)
