import numpy as np
import pytest

from trajrisk.plans import Plan


def test_from_waypoints_equal_steps_on_polyline():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    plan = Plan.from_waypoints(pts, step=0.07)
    steps = np.linalg.norm(np.diff(plan.states, axis=0), axis=1)
    assert plan.T == int(np.ceil(3.0 / 0.07))
    # equal arc length; a step that cuts the corner is shorter than 3/T
    arc = 3.0 / plan.T
    assert np.all(steps <= arc + 1e-12)
    assert np.sum(np.abs(steps - arc) > 1e-12) <= 1
    np.testing.assert_array_equal(plan.states[0], pts[0])
    np.testing.assert_array_equal(plan.states[-1], pts[-1])
    np.testing.assert_allclose(plan.controls, np.diff(plan.states, axis=0))


def test_from_waypoints_steps():
    plan = Plan.from_waypoints([[0, 0], [1, 1]], steps=10)
    assert plan.T == 10 and plan.states.shape == (11, 2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(points=[[0, 0]], step=0.1), "waypoints: need at least two points"),
        (dict(points=[[0, 0], [1, 0]], step=2.0), "step: 2 is larger than the path length 1"),
        (dict(points=[[0, 0], [1, 0]], step=-1.0), "step: must be a positive number"),
        (dict(points=[[0, 0], [np.nan, 0]], step=0.1), "waypoints: contains NaN or inf"),
        (dict(points=[[0, 0], [0, 0]], step=0.1), "zero length"),
        (dict(points=[[0, 0], [1, 0]], steps=0), "steps: must be a positive integer"),
        (dict(points=[[0, 0], [1, 0]]), "exactly one of step or steps"),
    ],
)
def test_from_waypoints_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Plan.from_waypoints(**kwargs)


def test_plan_needs_two_states():
    with pytest.raises(ValueError, match="plan.states: a plan needs at least two states"):
        Plan.from_states([[0.0, 0.0]])
    with pytest.raises(ValueError, match="plan.controls: expected 2 controls"):
        Plan(states=np.zeros((3, 2)), controls=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="plan.states: contains NaN"):
        Plan(states=[[0, 0], [np.inf, 0]], controls=[[0, 0]])
