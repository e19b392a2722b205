"""The closed loop of a reproduction: the stop rule, the world's step and reproduce()."""

from dataclasses import dataclass

import numpy as np
import pytest

from imitlang.world.control import CHECK_EVERY, EPISODE_LAPS, Episode, StopRule, reproduce
from imitlang.world.shapes import laps_traced, outline
from imitlang.world.simulated_robot import SimulatedRobot

CENTER = np.array([1.0, -0.5])
RADIUS = 0.5
STEP = 0.05


def _circle_rule(**kwargs) -> StopRule:
    return StopRule(outline("circle", RADIUS, CENTER, "ccw"), CENTER, RADIUS, **kwargs)


def _circle_path(laps: float, n_per_lap: int = 100) -> np.ndarray:
    """Points on the circle, going counter-clockwise ``laps`` times from angle 0."""
    angle = np.linspace(0.0, 2 * np.pi * laps, int(round(laps * n_per_lap)) + 1)
    return CENTER + RADIUS * np.column_stack([np.cos(angle), np.sin(angle)])


@dataclass
class _Step:
    displacement: np.ndarray


class CirclePolicy:
    """Steps counter-clockwise round CENTER, pulling the hand back onto the circle."""

    def __init__(self, step: float = STEP) -> None:
        self.step_length = step
        self.calls = 0

    def step(self, hand, velocity, object_position):
        self.calls += 1
        rel = np.asarray(hand) - CENTER
        r = np.hypot(*rel)
        tangent = np.array([-rel[1], rel[0]]) / r
        radial = -(r - RADIUS) * rel / r
        return _Step(self.step_length * tangent + radial)


class StraightPolicy:
    """Pushes the hand to the right, whatever the state."""

    def step(self, hand, velocity, object_position):
        return _Step(np.array([STEP, 0.0]))


def _episode(n_ticks: int = 600, stop: StopRule | None = None, hand=None) -> Episode:
    hand = CENTER + [RADIUS, 0.0] if hand is None else hand
    return Episode(SimulatedRobot(hand, [0.3, 0.4]), n_ticks, stop)


def test_stop_rule_defaults():
    rule = _circle_rule()
    assert rule.laps == EPISODE_LAPS == 2.0
    assert rule.check_every == CHECK_EVERY == 20


def test_stop_rule_ends_after_enough_laps_on_a_check_tick():
    path = _circle_path(2.5)
    rule = _circle_rule()
    assert rule.ends(path, 40)
    # Not a check tick: the rule does not look at the path.
    assert not rule.ends(path, 41)
    assert not rule.ends(path, 39)


def test_stop_rule_does_not_end_before_the_laps():
    rule = _circle_rule()
    assert not rule.ends(_circle_path(1.5), 40)
    # With a lower lap count the same path is enough.
    assert _circle_rule(laps=1.0).ends(_circle_path(1.5), 40)


def test_stop_rule_counts_laps_only_from_where_the_path_reached_the_shape():
    # A path going round the centre far inside the circle never comes near the outline.
    angle = np.linspace(0.0, 6 * np.pi, 301)
    inner = CENTER + 0.05 * np.column_stack([np.cos(angle), np.sin(angle)])
    assert not _circle_rule().ends(inner, 20)


def test_stop_rule_check_every_is_respected():
    rule = _circle_rule(check_every=7)
    path = _circle_path(3.0)
    assert rule.ends(path, 14)
    assert not rule.ends(path, 20)


def test_episode_needs_a_tick():
    with pytest.raises(ValueError):
        _episode(n_ticks=0)


def test_episode_state_is_the_robots_state_and_a_copy():
    episode = _episode()
    hand, velocity, obj = episode.state()
    np.testing.assert_allclose(hand, CENTER + [RADIUS, 0.0])
    np.testing.assert_allclose(velocity, [0.0, 0.0])
    np.testing.assert_allclose(obj, [0.3, 0.4])
    hand[:] = 99.0
    obj[:] = 99.0
    hand2, _, obj2 = episode.state()
    np.testing.assert_allclose(hand2, CENTER + [RADIUS, 0.0])
    np.testing.assert_allclose(obj2, [0.3, 0.4])


def test_episode_without_stop_rule_ends_by_ticks():
    episode = _episode(n_ticks=5)
    for tick in range(1, 5):
        assert episode.advance([0.01, 0.0]) is False
        assert episode.ticks == tick
        assert not episode.over and episode.ended_by is None
    assert episode.advance([0.01, 0.0]) is True
    assert episode.over and episode.ended_by == "ticks"
    assert episode.path.shape == (6, 2)
    np.testing.assert_allclose(episode.path[-1], CENTER + [RADIUS + 0.05, 0.0])


def test_episode_refuses_a_command_after_the_end():
    episode = _episode(n_ticks=1)
    assert episode.advance([0.01, 0.0])
    with pytest.raises(RuntimeError):
        episode.advance([0.01, 0.0])
    assert episode.ticks == 1
    assert len(episode.path) == 2


def test_episode_ends_by_laps_on_a_check_tick():
    rule = _circle_rule()
    episode = _episode(n_ticks=600, stop=rule)
    policy = CirclePolicy()
    while not episode.advance(policy.step(*episode.state()).displacement):
        pass
    assert episode.ended_by == "laps"
    assert episode.ticks % CHECK_EVERY == 0
    assert episode.ticks < 600
    assert laps_traced(episode.path, CENTER, rule.outline, RADIUS) >= EPISODE_LAPS


def test_reproduce_round_a_circle_ends_by_laps_after_about_two_laps():
    rule = _circle_rule()
    episode = _episode(n_ticks=600, stop=rule)
    policy = CirclePolicy()
    path = reproduce(policy, episode)
    assert episode.ended_by == "laps"
    assert episode.ticks % CHECK_EVERY == 0
    assert policy.calls == episode.ticks
    assert path.shape == (episode.ticks + 1, 2)
    laps = laps_traced(path, CENTER, rule.outline, RADIUS)
    # At most one check interval's worth of extra angle beyond two laps.
    assert EPISODE_LAPS <= laps <= EPISODE_LAPS + CHECK_EVERY * STEP / (2 * np.pi * RADIUS) + 0.02
    # The hand stayed on the circle.
    np.testing.assert_allclose(np.hypot(*(path - CENTER).T), RADIUS, atol=0.01)


def test_reproduce_pushing_straight_ends_by_ticks():
    episode = _episode(n_ticks=50, stop=_circle_rule())
    start = episode.state()[0]
    path = reproduce(StraightPolicy(), episode)
    assert episode.ended_by == "ticks"
    assert episode.ticks == 50
    assert path.shape == (51, 2)
    np.testing.assert_allclose(path[-1], start + [50 * STEP, 0.0])


def test_reproduce_calls_on_tick_with_tick_hand_before_and_prediction():
    seen = []
    episode = _episode(n_ticks=4)
    path = reproduce(StraightPolicy(), episode, on_tick=lambda tick, hand, p: seen.append((tick, hand, p)))
    assert [s[0] for s in seen] == [0, 1, 2, 3]
    for tick, hand, prediction in seen:
        np.testing.assert_allclose(hand, path[tick])
        np.testing.assert_allclose(prediction.displacement, [STEP, 0.0])


def test_reproduce_on_a_finished_episode_returns_its_path():
    episode = _episode(n_ticks=2)
    reproduce(StraightPolicy(), episode)
    policy = CirclePolicy()
    path = reproduce(policy, episode)
    assert policy.calls == 0
    assert path.shape == (3, 2)


def test_the_lap_counter_of_a_growing_path_agrees_with_laps_traced():
    from imitlang.world.shapes import laps_traced

    rng = np.random.default_rng(0)
    rule = _circle_rule()
    counter = rule.tracker()
    path = np.vstack([np.linspace([0.0, -3.0], [0.0, -1.0], 40), _circle_path(3.0)])
    path = path + 0.01 * rng.standard_normal(path.shape)
    for end in range(2, len(path), 17):
        expected = laps_traced(path[:end], rule.center, rule.outline, rule.scale)
        assert counter.update(path[:end]) == pytest.approx(expected, abs=1e-9)
