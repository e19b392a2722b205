"""Shared task regions: the Normal-inverse-gamma pieces and the sharing itself."""

import numpy as np
import pytest
from scipy import integrate, stats

from imitlang.learning.demonstration import CONTEXT_CHANNELS
from imitlang.learning.selection import log_relevance
from imitlang.learning.sharing import RegionPrior, fit_shared_regions, nig_log_evidence, nig_posterior, share_channel

PRIOR = (np.array([0.3]), 0.5, 2.0, np.array([0.8]))  # mu0, kappa0, alpha0, beta0 of one dimension


def test_evidence_of_one_sample_is_the_prior_predictive_student_t():
    mu0, kappa0, alpha0, beta0 = PRIOR
    for x in (-2.0, 0.3, 1.7):
        expected = stats.t.logpdf(x, 2 * alpha0, loc=mu0[0], scale=np.sqrt(beta0[0] * (kappa0 + 1) / (alpha0 * kappa0)))
        assert nig_log_evidence(np.array([[x]]), *PRIOR) == pytest.approx(expected, abs=1e-10)


def test_evidence_is_the_integral_of_likelihood_times_prior():
    """Two samples, worked numerically: p(x) = int int N(x|mu, s2) N(mu|mu0, s2/k0) IG(s2|a0, b0)."""
    mu0, kappa0, alpha0, beta0 = PRIOR
    x = np.array([0.1, 1.2])

    def integrand(mu, s2):
        likelihood = stats.norm.pdf(x[0], mu, np.sqrt(s2)) * stats.norm.pdf(x[1], mu, np.sqrt(s2))
        return likelihood * stats.norm.pdf(mu, mu0[0], np.sqrt(s2 / kappa0)) * stats.invgamma.pdf(s2, alpha0,
                                                                                               scale=beta0[0])

    # a fine grid in (mu, log s2), trapezoid rule: ds2 = s2 d(log s2)
    mu = np.linspace(-15.0, 15.0, 1501)[:, None]
    log_s2 = np.linspace(np.log(1e-5), np.log(200.0), 1001)[None, :]
    s2 = np.exp(log_s2)
    density = integrand(mu, s2) * s2
    value = integrate.trapezoid(integrate.trapezoid(density, log_s2[0], axis=1), mu[:, 0])
    assert nig_log_evidence(x[:, None], *PRIOR) == pytest.approx(np.log(value), abs=1e-4)


def test_batch_posterior_equals_one_sample_at_a_time():
    rng = np.random.default_rng(3)
    x = rng.normal(1.0, 0.5, size=(7, 2))
    mu0, kappa0, alpha0, beta0 = np.array([0.0, 2.0]), 0.2, 1.5, np.array([0.3, 0.6])
    batch = nig_posterior(x, mu0, kappa0, alpha0, beta0)
    state = (mu0, kappa0, alpha0, beta0)
    for row in x:
        state = nig_posterior(row[None], *state)
    for a, b in zip(batch, state):
        np.testing.assert_allclose(a, b)


def test_tasks_alike_share_and_tasks_apart_do_not_over_many_seeds():
    """Four tasks of 4 samples: 0 and 1 alike, 2 and 3 each elsewhere (3 also narrower)."""
    right = 0
    for seed in range(50):
        rng = np.random.default_rng(seed)
        samples = [rng.normal(0.0, 1.0, (4, 1)), rng.normal(0.0, 1.0, (4, 1)),
                   rng.normal(6.0, 1.0, (4, 1)), rng.normal(-6.0, 0.3, (4, 1))]
        allx = np.concatenate(samples)
        mu0, kappa0, alpha0, beta0 = RegionPrior().hyperparameters(allx)
        groups = share_channel(samples, mu0, kappa0, alpha0, beta0)
        right += groups == [[0, 1], [2], [3]]
    assert right >= 45, right


def test_sharing_is_equivariant_to_the_order_of_tasks():
    rng = np.random.default_rng(0)
    samples = [rng.normal(m, 1.0, (4, 2)) for m in (0.0, 0.1, 5.0, 5.2, 9.0)]
    mu0, kappa0, alpha0, beta0 = RegionPrior().hyperparameters(np.concatenate(samples))
    groups = share_channel(samples, mu0, kappa0, alpha0, beta0)
    perm = [3, 0, 4, 2, 1]
    permuted = share_channel([samples[p] for p in perm], mu0, kappa0, alpha0, beta0)
    back = sorted(sorted(perm[i] for i in g) for g in permuted)
    assert back == groups


def _contexts(rng):
    """Three tasks in the paper's context layout: 0 and 1 differ by speech only, 2 by the object."""
    rows, labels = [], []
    for t, (obj, word) in enumerate([((0.0, 1.5), 0), ((0.0, 1.5), 1), ((1.0, -0.9), None)]):
        for _ in range(4):
            hand = rng.uniform([-0.25, -1.5], [0.25, -1.25])
            o = np.array(obj) + rng.uniform(-0.3, 0.3, 2)
            speech = rng.dirichlet([1, 1, 1]) if word is None else np.eye(3)[word] * 0.8 + 0.1 + rng.normal(0, 0.02, 3)
            rows.append(np.concatenate([hand, o, speech]))
            labels.append(t)
    return np.array(rows), np.array(labels)


def test_the_learner_finds_which_tasks_share_each_channel_over_many_seeds():
    found = []
    for seed in range(20):
        contexts, labels = _contexts(np.random.default_rng(seed))
        found.append(fit_shared_regions(contexts, labels, 3, CONTEXT_CHANNELS).shared)
    assert sum(s["hand"] == [[0, 1, 2]] for s in found) >= 15  # measured 16 of 20
    assert sum(s["object"] == [[0, 1], [2]] for s in found) >= 19  # measured 20 of 20
    assert sum(s["speech"] == [[0], [1], [2]] for s in found) >= 17  # measured 18 of 20


def test_a_shared_channel_cancels_between_the_tasks_that_share_it():
    rng = np.random.default_rng(1)
    for seed in range(5):
        contexts, labels = _contexts(np.random.default_rng(seed))
        regions = fit_shared_regions(contexts, labels, 3, CONTEXT_CHANNELS)
        for name, groups in regions.shared.items():
            part = CONTEXT_CHANNELS[name]
            for group in groups:
                for t in group[1:]:
                    np.testing.assert_array_equal(regions.means[t, part], regions.means[group[0], part])
                    np.testing.assert_array_equal(regions.variances[t, part], regions.variances[group[0], part])
        # Tasks sharing hand and object: moving those leaves their score difference unchanged.
        pairs = [(t, u) for t in range(3) for u in range(t + 1, 3)
                 if all(any(t in g and u in g for g in regions.shared[c]) for c in ("hand", "object"))]
        assert pairs
        scene = contexts[0].copy()
        for t, u in pairs:
            base = np.subtract(*log_relevance(regions, scene)[[t, u]])
            for _ in range(5):
                moved = scene.copy()
                moved[:4] += rng.normal(0, 0.5, 4)
                assert np.subtract(*log_relevance(regions, moved)[[t, u]]) == pytest.approx(base)


def test_channels_must_cover_the_context_and_tasks_must_have_members():
    contexts, labels = _contexts(np.random.default_rng(2))
    with pytest.raises(ValueError, match="cover each"):
        fit_shared_regions(contexts, labels, 3, {"hand": slice(0, 2), "speech": slice(4, None)})
    with pytest.raises(ValueError, match=r"tasks \[3\] have no member"):
        fit_shared_regions(contexts, labels, 4, CONTEXT_CHANNELS)


def test_channel_variance_scale_replaces_the_common_one_for_that_channel_only():
    prior = RegionPrior(variance_scale=0.3, channel_variance_scales=(("object", 0.1),))
    x = np.random.default_rng(0).normal(0.0, 2.0, (20, 2))
    *_, beta_object = prior.hyperparameters(x, "object")
    *_, beta_speech = prior.hyperparameters(x, "speech")
    np.testing.assert_allclose(beta_object / beta_speech, 1 / 3)
    assert prior.scale_of(None) == prior.scale_of("hand") == 0.3


def test_regions_of_tasks_far_apart_stay_near_their_members_spread_over_many_seeds():
    """Two tasks whose channel values lie far apart (most of the channel's variance is between them).

    Four members each: the prior still widens each region, but with the object channel's scale by
    less than 2.5 times the true spread, with the common scale (0.3 of the total variance, which is
    nearly all between the tasks, here the speech channel's) by more than 3 times.
    """
    ratios = {"object": [], "speech": []}
    for seed in range(30):
        rng = np.random.default_rng(seed)
        x = np.concatenate([rng.normal(-1.5, 0.2, (4, 1)), rng.normal(1.5, 0.2, (4, 1))])
        labels = np.repeat([0, 1], 4)
        for channel in ratios:
            regions = fit_shared_regions(x, labels, 2, {channel: slice(0, 1)})
            assert regions.shared[channel] == [[0], [1]]
            ratios[channel].append(np.sqrt(regions.variances[:, 0]).max() / 0.2)
    assert np.median(ratios["object"]) < 2.5, np.median(ratios["object"])
    assert np.median(ratios["speech"]) > 3.0, np.median(ratios["speech"])


def _paper2010_like_contexts(rng):
    """Contexts of 5 tasks x 4 demonstrations: a, b, c each hear one word, d and e any sound."""
    vertices = np.eye(3)
    speech = [vertices[t] + rng.normal(0, 0.03, (4, 3)) for t in range(3)]
    speech += [rng.dirichlet(np.ones(3), 4) for _ in range(2)]
    centres = ([0, 1.5], [0, 1.5], [0, 1.5], [-0.6, -0.9], [1, -0.9])
    objects = np.concatenate([rng.normal(m, 0.2, (4, 2)) for m in centres])
    hands = rng.normal([0, -1.4], 0.1, (20, 2))
    return np.concatenate([hands, objects, np.concatenate(speech)], axis=1), np.repeat(np.arange(5), 4), speech


def test_speech_verdicts_and_background_regions_agree_over_many_seeds():
    from imitlang.learning.selection import speech_switch_fraction
    from imitlang.learning.sharing import speech_background_regions

    sp = CONTEXT_CHANNELS["speech"]
    right = 0
    for seed in range(20):
        contexts, labels, _ = _paper2010_like_contexts(np.random.default_rng(seed))
        first = fit_shared_regions(contexts, labels, 5, CONTEXT_CHANNELS)
        regions, fraction, triggers = speech_background_regions(first, contexts, labels, sp, 0.4)
        np.testing.assert_allclose(fraction, speech_switch_fraction(regions, contexts, labels, sp))
        assert np.array_equal(triggers, fraction > 0.4)  # the verdicts are those of the regions returned
        right += triggers.tolist() == [True, True, True, False, False]
    assert right >= 19, right


def test_background_channel_gives_the_untriggered_tasks_one_region_and_the_others_their_own():
    from imitlang.learning.sharing import with_background_channel

    rng = np.random.default_rng(3)
    contexts, labels, speech = _paper2010_like_contexts(rng)
    regions = fit_shared_regions(contexts, labels, 5, CONTEXT_CHANNELS)
    after = with_background_channel(regions, contexts, labels, "speech", CONTEXT_CHANNELS["speech"], np.array([3, 4]))
    sp = CONTEXT_CHANNELS["speech"]
    np.testing.assert_array_equal(after.means[3, sp], after.means[4, sp])
    np.testing.assert_array_equal(after.variances[3, sp], after.variances[4, sp])
    np.testing.assert_allclose(after.means[3, sp], contexts[12:, sp].mean(axis=0), atol=0.01)
    assert [3, 4] in after.shared["speech"] and all(len(g) == 1 for g in after.shared["speech"] if 3 not in g)
    for t in range(3):  # a trigger task's region comes from its own sounds only
        np.testing.assert_allclose(after.means[t, sp], speech[t].mean(axis=0), atol=0.01)
    other = np.r_[0:4]
    np.testing.assert_array_equal(after.means[:, other], regions.means[:, other])
    assert after.shared["object"] == regions.shared["object"]
    # the speech term no longer differs between d and e, whatever is said
    for sound in rng.dirichlet(np.ones(3), 20):
        scene = np.concatenate([[0, -1.4], [-0.6, -0.9], sound])
        z = log_relevance(after, scene) - log_relevance(after, np.concatenate([scene[:4], [1 / 3] * 3]))
        assert z[3] == pytest.approx(z[4])


def test_tasks_alike_in_a_channel_with_all_its_variance_within_tasks_share_it_over_many_seeds():
    """Five tasks whose hand starts come from one region: the hand channel's scale keeps them together."""
    together = {"hand": 0, "speech": 0}
    for seed in range(50):
        rng = np.random.default_rng(seed)
        x = rng.uniform([-0.25, -1.5], [0.25, -1.25], (20, 2))
        labels = np.repeat(np.arange(5), 4)
        for channel in together:
            shared = fit_shared_regions(x, labels, 5, {channel: slice(0, 2)}).shared[channel]
            together[channel] += shared == [[0, 1, 2, 3, 4]]
    assert together["hand"] >= 45, together
    assert together["hand"] > together["speech"], together


def test_the_evidence_from_sufficient_statistics_is_the_evidence_of_the_samples():
    from imitlang.learning.sharing import _log_evidence_of, _statistics

    rng = np.random.default_rng(8)
    for n in (1, 2, 7):
        x = rng.normal(3.0, 0.2, size=(n, 3))
        mu0, beta0 = np.array([0.1, 3.0, -1.0]), np.array([0.4, 0.2, 0.9])
        assert _log_evidence_of(*_statistics(x), mu0, 0.3, 2.0, beta0) == pytest.approx(
            nig_log_evidence(x, mu0, 0.3, 2.0, beta0), abs=1e-9)


# --- the speech verdict from the evidence ------------------------------------------------------

COMMON_OBJECT, COMMON_HAND = ((-1.0, 1.0), (1.0, 2.0)), ((-0.25, 0.25), (-1.5, -1.25))


def contexts_beside_words(rng, object_box=((1.1, 1.85), (1.0, 1.75)), hand_box=((0.35, 0.85), (-1.5, -1.25)), n=4):
    """Three word tasks in one scene, an object task and a hand task whose boxes touch that scene's.

    The layout of the random task sets (`world.random_scenario`): the word tasks' objects lie in the common
    object region and their hands start in the common hand region; task 3 has an object region of its own
    0.1 to the right of the common one, task 4 a hand region of its own 0.1 to the right of the common one.
    Speech as the oracle hears it: a word 0.9 in its own dimension and 0.2 in the others, plus noise
    0.05; random sounds uniform in [0.1, 0.6].
    """
    tasks = [(COMMON_HAND, COMMON_OBJECT, 0), (COMMON_HAND, COMMON_OBJECT, 1), (COMMON_HAND, COMMON_OBJECT, 2),
             (COMMON_HAND, object_box, None), (hand_box, COMMON_OBJECT, None)]
    rows = []
    for hand, obj, word in tasks:
        for _ in range(n):
            h = rng.uniform([hand[0][0], hand[1][0]], [hand[0][1], hand[1][1]])
            o = rng.uniform([obj[0][0], obj[1][0]], [obj[0][1], obj[1][1]])
            s = rng.uniform(0.1, 0.6, 3) if word is None else np.where(np.arange(3) == word, 0.9, 0.2) + rng.normal(
                0, 0.05, 3)
            rows.append(np.concatenate([h, o, s]))
    return np.array(rows), np.repeat(np.arange(len(tasks)), n)


WORD_TASKS = [True, True, True, False, False]


def test_a_task_beside_word_tasks_is_not_judged_triggered_by_their_words_over_many_seeds():
    """The switch fraction's failure: another task's word, heard in the object task's scene, switches it. The
    scene term alone halves it where the object and hand regions touch the word tasks' scene (four
    demonstrations: chance makes them look shared); the sounds term removes most of what is left."""
    from imitlang.learning.sharing import speech_background_regions, speech_trigger_evidence

    sp = CONTEXT_CHANNELS["speech"]
    switch_wrong, scene_wrong, evidence_wrong = np.zeros(5, int), np.zeros(5, int), np.zeros(5, int)
    for seed in range(40):
        contexts, labels = contexts_beside_words(np.random.default_rng(seed))
        first = fit_shared_regions(contexts, labels, 5, CONTEXT_CHANNELS)
        _, _, switch = speech_background_regions(first, contexts, labels, sp, 0.4)
        switch_wrong += switch != WORD_TASKS
        scene_wrong += speech_trigger_evidence(contexts, labels, 5, CONTEXT_CHANNELS)[1] != WORD_TASKS
        evidence_wrong += speech_trigger_evidence(contexts, labels, 5, CONTEXT_CHANNELS, sounds_apart=True)[1] \
            != WORD_TASKS
    assert switch_wrong[3] >= 30 and switch_wrong[4] >= 15, switch_wrong  # measured 38 and 23 of 40
    assert scene_wrong[:3].sum() == 0 and scene_wrong.sum() < 0.8 * switch_wrong.sum(), scene_wrong  # 46 vs 61
    assert evidence_wrong.sum() <= 8, evidence_wrong  # measured 5: the object task 4 times, the hand task once


def test_the_evidence_verdict_finds_the_word_tasks_of_paper2010_like_contexts_over_many_seeds():
    from imitlang.learning.sharing import speech_trigger_evidence

    right = {False: 0, True: 0}  # the scene term alone, and with the sounds term
    for seed in range(20):
        contexts, labels, _ = _paper2010_like_contexts(np.random.default_rng(seed))
        for sounds_apart in right:
            log_bf, triggers = speech_trigger_evidence(contexts, labels, 5, CONTEXT_CHANNELS, sounds_apart=sounds_apart)
            assert np.array_equal(triggers, log_bf > 0)
            right[sounds_apart] += triggers.tolist() == WORD_TASKS
    assert min(right.values()) >= 19, right


def test_a_task_split_in_two_keeps_its_verdict_in_both_halves_over_many_seeds():
    """As a grouping that splits a task gives it: a word task's halves hear one word, an object task's random sounds."""
    from imitlang.learning.sharing import speech_background_regions, speech_trigger_evidence

    switch_wrong = evidence_wrong = scene_wrong = 0
    for seed in range(20):
        contexts, labels = contexts_beside_words(np.random.default_rng(seed), object_box=((-1.95, -1.2), (0.5, 1.25)),
                                                 hand_box=((0.5, 1.0), (-1.1, -0.85)), n=8)
        for task in (0, 3, 4):
            split = labels.copy()
            split[np.flatnonzero(labels == task)[4:]] = 5
            truth = WORD_TASKS + [WORD_TASKS[task]]
            first = fit_shared_regions(contexts, split, 6, CONTEXT_CHANNELS)
            switch_wrong += int(np.sum(speech_background_regions(first, contexts, split, CONTEXT_CHANNELS["speech"],
                                                                 0.4)[2] != truth))
            evidence_wrong += int(np.sum(speech_trigger_evidence(contexts, split, 6, CONTEXT_CHANNELS,
                                                                 sounds_apart=True)[1] != truth))
            scene_wrong += int(np.sum(speech_trigger_evidence(contexts, split, 6, CONTEXT_CHANNELS)[1] != truth))
    assert switch_wrong >= 60, switch_wrong  # measured 88 of 360 verdicts
    assert evidence_wrong <= 3, evidence_wrong  # measured 0
    assert scene_wrong <= 5, scene_wrong  # measured 2


def test_speech_triggers_no_task_alone_in_its_scene_and_the_speech_channel_is_required():
    """A word heard in one scene only tells nothing apart: the scene alone triggers that task (random task sets)."""
    from imitlang.learning.sharing import speech_trigger_evidence

    contexts, labels = contexts_beside_words(np.random.default_rng(4), object_box=((-1.0, -0.25), (-1.25, -0.5)))
    alone = np.isin(labels, [0, 3])  # one word task and an object task far from it: each alone in its scene
    log_bf, triggers = speech_trigger_evidence(contexts[alone], (labels[alone] == 3).astype(int), 2, CONTEXT_CHANNELS)
    assert not triggers.any(), log_bf
    log_bf, triggers = speech_trigger_evidence(contexts[labels == 0], np.zeros(4, int), 1, CONTEXT_CHANNELS)
    assert log_bf.tolist() == [-np.inf] and not triggers[0]
    with pytest.raises(ValueError, match="speech channel 'speech'"):
        speech_trigger_evidence(contexts, labels, 5, {"hand": slice(0, 2), "object": slice(2, None)})


def test_the_scale_mixture_of_one_scale_is_that_scale_s_evidence():
    from imitlang.learning.sharing import _log_evidence_of, _mixture_evidence, _statistics

    x = np.random.default_rng(2).normal(0.4, 0.1, (5, 3))
    hypers = [RegionPrior().hyperparameters(x, "speech", scale) for scale in (0.01, 1.0)]
    stats = _statistics(x)
    assert _mixture_evidence(*stats, hypers[:1]) == pytest.approx(_log_evidence_of(*stats, *hypers[0]))
    each = [_log_evidence_of(*stats, *h) for h in hypers]
    assert _mixture_evidence(*stats, hypers) == pytest.approx(np.log(np.mean(np.exp(each))))
