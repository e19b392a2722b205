"""The simulated demonstrator draws each task like a person with a mouse."""

import numpy as np
import pytest

from imitlang.evaluation.metrics import reproduction_quality
from imitlang.learning.demonstration import Demonstration
from imitlang.learning.policy import policy_outputs
from imitlang.world.hand_paths import demonstrate, object_for_task, sample_region
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import load_scenario

SCENARIO = load_scenario("paper2010")


@pytest.mark.parametrize("task", SCENARIO.tasks, ids=lambda t: t.name)
def test_every_demonstration_traces_its_shape_in_its_direction(task):
    for seed in range(5):
        rng = np.random.default_rng(seed)
        obj = object_for_task(task, rng)
        start = sample_region(SCENARIO.hand_start, rng)
        hand = demonstrate(task, start, obj, SCENARIO.noise, rng)
        np.testing.assert_allclose(hand[0], start, atol=0.03)  # tremor and pixel grid
        shape = IdealShape.in_scene(task, obj)
        q = reproduction_quality(hand, shape.outline, shape.center, shape.scale, task.direction, shape.measure,
                                 tolerance=0.15, min_laps=1.5)
        assert q.success, (task.name, seed, q)


def test_no_two_demonstrations_are_the_same():
    task = SCENARIO.tasks[0]
    rng = np.random.default_rng(0)
    obj, start = np.array([0.0, 1.5]), np.array([0.0, -1.4])
    a = demonstrate(task, start, obj, SCENARIO.noise, rng)
    b = demonstrate(task, start, obj, SCENARIO.noise, rng)
    assert a.shape != b.shape or not np.allclose(a, b)
    again = demonstrate(task, start, obj, SCENARIO.noise, np.random.default_rng(0))
    np.testing.assert_array_equal(again, a)  # the same generator state gives the same demonstration


def test_pixel_grid_and_uneven_speed():
    rng = np.random.default_rng(1)
    hand = demonstrate(SCENARIO.tasks[2], np.array([0.0, -1.4]), np.zeros(2), SCENARIO.noise, rng)
    grid = SCENARIO.noise.pixel
    np.testing.assert_allclose(hand / grid, np.round(hand / grid), atol=1e-9)
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    assert steps.std() / steps.mean() > 0.15


def test_policy_outputs_are_unit_directions_and_amplitudes():
    hand = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    out = policy_outputs(hand)
    np.testing.assert_allclose(out[:, :2], np.tile([1.0, 0.0], (49, 1)))
    np.testing.assert_allclose(out[:, 2], 1 / 49)


def test_demonstration_refuses_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        Demonstration(np.array([[0, 0], [1, np.nan], [2, 2]]), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        Demonstration(np.zeros((5, 3)), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="object_position"):
        Demonstration(np.zeros((5, 2)), np.zeros(3), np.zeros(3))
