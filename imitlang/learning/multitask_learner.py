"""The learner: what it holds, what it has found, and how it acts.

A thin stateful class over the pure functions of :mod:`imitlang.learning.grouping`,
:mod:`imitlang.learning.selection` and :mod:`imitlang.learning.ilogmr`. It never sees a task
label. The services wire it to the bus; a recorder observes it through the
grouping observer. Two variants are named: ``paper`` (the printed equations)
and ``default`` (the project's measured choice; ``docs/algorithm.md`` gives
every departure and its evidence).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.special import expit

from imitlang.numerics.seeds import episode_rng

from .demonstration import CONTEXT_CHANNELS, SPEECH_DIMS, Demonstration
from .framing import FRAMINGS, Framing
from .grouping import GroupingConfig, GroupingResult, GroupingState, group, group_incrementally, regroup
from .ilogmr import ILOGMR
from .selection import TaskRegions, fit_task_regions, log_relevance, speech_concentration, speech_switch_fraction
from .sharing import (
    RegionPrior,
    fit_shared_regions,
    speech_background_regions,
    speech_trigger_evidence,
    with_background_channel,
)
from .task_sounds import task_sound_vectors

__all__ = [
    "LearnerConfig", "SPEECH_VERDICTS", "VARIANTS", "LearnedTask", "Selection", "Learner", "learner_config", "Grouper",
]

#: ``grouper(demonstrations, grouping_config, rng) -> GroupingResult``: how :meth:`Learner.learn` groups
#: when it is not the paper's grouping (II-C).
Grouper = Callable[[Sequence[Demonstration], GroupingConfig, np.random.Generator], GroupingResult]

#: The ways of judging whether speech triggers a task (:attr:`LearnerConfig.speech_verdict`).
SPEECH_VERDICTS = ("switch", "scene", "scene-sounds")


@dataclass(frozen=True)
class LearnerConfig:
    """Everything the learner's behaviour depends on.

    Attributes
    ----------
    name : str
        The variant's name, for outputs.
    grouping : GroupingConfig
    regions : {"separate", "shared"}
        "separate": every task has its own Gaussian region in every context
        dimension, from its members alone (II-D as printed,
        :func:`imitlang.learning.selection.fit_task_regions`). "shared": tasks that
        are alike in a context channel share one Gaussian there
        (:func:`imitlang.learning.sharing.fit_shared_regions`).
    region_prior : RegionPrior
        The prior of shared regions (used with ``regions="shared"``).
    variance_floor : float
        Task-region variances are at least this fraction of the pooled
        variance of their dimension (II-D; 0 as printed; separate regions).
    variance_prior : float
        Pseudo-count of the shrinkage of task-region variances towards the
        pooled variance (:func:`imitlang.learning.selection.fit_task_regions`; 0 as printed).
    predictive : bool
        Score task regions with the Student-t posterior predictive instead of
        the Gaussian (False as printed).
    n_neighbours, n_components : int
        N and M of ILO-GMR (II-E).
    speech_verdict : {"switch", "scene", "scene-sounds"}
        How the learner finds whether speech triggers a task. "switch": other
        sounds heard make it select another task in that task's typical scene
        more often than ``speech_switch_threshold``
        (:func:`imitlang.learning.selection.speech_switch_fraction`).
        "scene": the Bayes factor of "what is heard tells the task apart from
        another task done in the same scene" is positive
        (:func:`imitlang.learning.sharing.speech_trigger_evidence`).
        "scene-sounds": the same, its sounds also standing apart from the
        sounds of the tasks speech does not trigger (``sounds_apart`` there).
    speech_switch_threshold : float
        The switch fraction above which speech triggers a task (``speech_verdict="switch"``).
    speech_background : bool
        With shared regions: once the learner has found the tasks speech does
        not trigger, they get one speech region fitted on all their sounds,
        and each task it triggers its own
        (:func:`imitlang.learning.sharing.with_background_channel`); with the
        switch verdict, the verdicts are taken again with these regions until
        they agree (:func:`imitlang.learning.sharing.speech_background_regions`).
        False: the regions found first select (and give the switch verdicts).
    hearing : {"default", "printed"}
        How the learner hears (II-A): with the speech source's measured
        encoder, or as printed (:class:`imitlang.speech.prototypes.PrintedSpeechEncoder`).
    task_sounds : bool
        Once grouped, select with a second speech channel: each sound's
        similarity to every found task's own demonstration sounds
        (:mod:`imitlang.learning.task_sounds`), when the hearing gives the
        sounds' dissimilarities (:meth:`Learner.learn`); needs shared regions.
        The verdicts on speech stay those of the environment's speech vector.
        A candidate, off in both variants (``docs/algorithm.md``, "The tasks'
        own sounds").
    """

    name: str
    grouping: GroupingConfig
    variance_floor: float = 0.0
    regions: str = "separate"
    region_prior: RegionPrior = RegionPrior()
    variance_prior: float = 0.0
    predictive: bool = False
    n_neighbours: int = 30
    n_components: int = 2
    speech_verdict: str = "switch"
    speech_switch_threshold: float = 0.4
    speech_background: bool = False
    hearing: str = "default"
    task_sounds: bool = False

    def __post_init__(self) -> None:
        if self.task_sounds and self.regions != "shared":
            raise ValueError("task_sounds needs regions='shared'")
        if self.speech_verdict not in SPEECH_VERDICTS:
            raise ValueError(f"speech_verdict must be one of {', '.join(SPEECH_VERDICTS)}, got {self.speech_verdict!r}")
        if self.hearing not in ("default", "printed"):
            raise ValueError(f"hearing must be 'default' or 'printed', got {self.hearing!r}")
        if self.regions not in ("separate", "shared"):
            raise ValueError(f"regions must be 'separate' or 'shared', got {self.regions!r}")


VARIANTS: dict[str, LearnerConfig] = {
    "paper": LearnerConfig(
        name="paper",
        grouping=GroupingConfig(
            framings=FRAMINGS, velocity_weight=1.0, compare_points=10, preference="printed", push="printed"
        ),
        variance_floor=0.0,
        hearing="printed",
    ),
    "default": LearnerConfig(
        name="default",
        grouping=GroupingConfig(
            framings=FRAMINGS[:2],
            velocity_weight=5.0,
            compare_points=30,
            preference="mean_one",
            push="inverted",
            framing_weight=3.8,
            join_fragments=True,
            method="spectral",
            difference="median",
        ),
        regions="shared",
        speech_background=True,
    ),
}


def learner_config(variant: str) -> LearnerConfig:
    """The configuration of a named variant."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {sorted(VARIANTS)}")
    return VARIANTS[variant]


@dataclass(frozen=True)
class LearnedTask:
    """A task the learner found.

    Attributes
    ----------
    index : int
        Position in :attr:`Learner.tasks`.
    column : int
        Candidate column of the membership matrix.
    members : array of int
        Demonstrations assigned to the task.
    framing : Framing
    speech_relevance : float
        How much what is said decides this task, in [0, 1]: with the switch
        verdict, the fraction of other sounds that change the selection in its
        scene (:func:`imitlang.learning.selection.speech_switch_fraction`);
        with the scene verdicts, the probability that speech triggers it
        (:func:`imitlang.learning.sharing.speech_trigger_evidence`, at even prior odds).
    speech_concentration : float
        Nats (:func:`imitlang.learning.selection.speech_concentration`), a diagnostic.
    speech_triggers : bool
        The verdict: ``speech_relevance`` above the config's
        ``speech_switch_threshold`` (switch) or above 1/2 (the others).
    """

    index: int
    column: int
    members: np.ndarray
    framing: Framing
    speech_relevance: float
    speech_concentration: float
    speech_triggers: bool


@dataclass(frozen=True)
class Selection:
    """The task chosen for a scene (II-D).

    Attributes
    ----------
    task : int
    framing : Framing
    log_scores : array, shape (n_tasks,)
        ``log R_t`` of every task.
    """

    task: int
    framing: Framing
    log_scores: np.ndarray


@dataclass
class Learner:
    """Holds demonstrations, groups them, selects and reproduces tasks.

    Parameters
    ----------
    config : LearnerConfig
    rng : numpy.random.Generator
        Initial memberships (and EM starts of a policy asked for without an episode).
    seed : int, optional
        With it, the EM starts of an episode's policy come from
        :func:`imitlang.numerics.seeds.episode_rng` (seed, "reproduction", episode).
    """

    config: LearnerConfig
    rng: np.random.Generator
    seed: int | None = None
    demonstrations: list[Demonstration] = field(default_factory=list)
    grouping: GroupingResult | None = None
    tasks: list[LearnedTask] = field(default_factory=list)
    regions: TaskRegions | None = None
    task_sound_regions: TaskRegions | None = None

    def add_demonstration(self, demonstration: Demonstration) -> None:
        """Store a demonstration; the speech vectors of all must have one length."""
        if self.demonstrations and len(demonstration.speech) != len(self.demonstrations[0].speech):
            raise ValueError(
                f"speech vector of length {len(demonstration.speech)}, earlier demonstrations have "
                f"{len(self.demonstrations[0].speech)}"
            )
        self.demonstrations.append(demonstration)

    @property
    def n_speech(self) -> int:
        return len(self.demonstrations[0].speech) if self.demonstrations else 0

    def learn(self, observer: Callable[[GroupingState], None] | None = None, incremental: bool = False,
              arrival_observer: Callable[[int, GroupingState], None] | None = None,
              grouper: Grouper | None = None, sound_dissimilarities: np.ndarray | None = None) -> GroupingResult:
        """Group the demonstrations, find each task's framing and region.

        Parameters
        ----------
        observer : callable, optional
            Receives every grouping state.
        incremental : bool
            Group as the demonstrations arrived, one at a time in their order
            (:func:`imitlang.learning.grouping.group_incrementally`); or, when the
            learner has grouped all but the last already, regroup from that
            grouping (:func:`imitlang.learning.grouping.regroup`).
        arrival_observer : callable, optional
            With ``incremental``, receives (arrival, state) for every step of
            every regrouping; ``observer`` then gets the last regrouping's.
        grouper : callable, optional
            ``grouper(demonstrations, grouping_config, rng) -> GroupingResult``
            instead of the paper's grouping (II-C), e.g. a baseline of
            :mod:`imitlang.evaluation.baselines`; the framings, regions and
            speech verdicts are then found as for the grouping's result.
        sound_dissimilarities : array, shape (n_demos, n_demos), optional
            Dissimilarities between the demonstrations' sounds, in units of
            the speech encoder's softmax temperature
            (:meth:`imitlang.speech.prototypes.SpeechEncoder.dissimilarities`);
            with ``config.task_sounds``, selection then also compares a
            scene's sound with each task's own sounds
            (:mod:`imitlang.learning.task_sounds`).
        """
        if grouper is not None:
            result = grouper(self.demonstrations, self.config.grouping, self.rng)
        elif incremental:
            held = len(self.demonstrations)
            if self.grouping is not None and self.grouping.memberships.shape[0] == held - 1:
                result = regroup(self.demonstrations, self.grouping, self.config.grouping, self.rng, observer)
            else:
                result = group_incrementally(self.demonstrations, self.config.grouping, self.rng, arrival_observer)[-1]
                if observer is not None:
                    for state in result.history:
                        observer(state)
        else:
            result = group(self.demonstrations, self.config.grouping, self.rng, observer)
        contexts = np.array([d.context for d in self.demonstrations])
        if self.config.regions == "shared":
            regions = fit_shared_regions(contexts, result.labels, result.n_tasks, CONTEXT_CHANNELS,
                                         self.config.region_prior)
        else:
            regions = fit_task_regions(
                contexts, result.labels, result.n_tasks, self.config.variance_floor, self.config.variance_prior,
                self.config.predictive,
            )
        concentration = speech_concentration(regions, SPEECH_DIMS)
        if self.config.speech_verdict != "switch":
            log_bf, triggers = speech_trigger_evidence(contexts, result.labels, result.n_tasks, CONTEXT_CHANNELS,
                                                       self.config.region_prior,
                                                       sounds_apart=self.config.speech_verdict == "scene-sounds")
            relevance = expit(log_bf)
            if self.config.regions == "shared" and self.config.speech_background and not triggers.all():
                regions = with_background_channel(regions, contexts, result.labels, "speech", SPEECH_DIMS,
                                                  np.flatnonzero(~triggers), self.config.region_prior)
        elif self.config.regions == "shared" and self.config.speech_background:
            regions, relevance, triggers = speech_background_regions(
                regions, contexts, result.labels, SPEECH_DIMS, self.config.speech_switch_threshold,
                self.config.region_prior)
        else:
            relevance = speech_switch_fraction(regions, contexts, result.labels, SPEECH_DIMS)
            triggers = relevance > self.config.speech_switch_threshold
        self.grouping = result
        self.regions = regions
        self.task_sound_regions = None
        if self.config.task_sounds and sound_dissimilarities is not None:
            self.task_sound_regions = self._task_sound_regions(contexts, result, triggers, sound_dissimilarities)
        self.tasks = [
            LearnedTask(
                index=t,
                column=int(result.columns[t]),
                members=np.flatnonzero(result.labels == t),
                framing=self.config.grouping.framings[result.framings[t]],
                speech_relevance=float(relevance[t]),
                speech_concentration=float(concentration[t]),
                speech_triggers=bool(triggers[t]),
            )
            for t in range(result.n_tasks)
        ]
        return result

    def _task_sound_regions(self, contexts: np.ndarray, result: GroupingResult, triggers: np.ndarray,
                            dissimilarities: np.ndarray) -> TaskRegions:
        """Shared regions over the context and the task-sound channel, the untriggered tasks'
        speech in one background region in both speech channels."""
        d = np.asarray(dissimilarities, dtype=float)
        if d.shape != (len(contexts), len(contexts)):
            raise ValueError(f"sound_dissimilarities must have shape {(len(contexts),) * 2}, got {d.shape}")
        vectors = task_sound_vectors(d, result.labels, result.n_tasks, leave_own=True)
        extended = np.hstack([contexts, vectors])
        n_context = contexts.shape[1]
        channels = {**CONTEXT_CHANNELS, "speech": slice(SPEECH_DIMS.start, n_context),
                    "task sounds": slice(n_context, None)}
        regions = fit_shared_regions(extended, result.labels, result.n_tasks, channels, self.config.region_prior)
        if self.config.speech_background and not triggers.all():
            for channel in ("speech", "task sounds"):
                regions = with_background_channel(regions, extended, result.labels, channel, channels[channel],
                                                  np.flatnonzero(~triggers), self.config.region_prior)
        return regions

    def _check_learned(self) -> None:
        if self.regions is None:
            raise RuntimeError("the learner has not grouped its demonstrations yet")

    def select(self, context: np.ndarray, sound_dissimilarities: np.ndarray | None = None) -> Selection:
        """The task to reproduce in a scene with this context (II-D).

        Parameters
        ----------
        context : array, shape (4 + n_speech,)
        sound_dissimilarities : array, shape (n_demos,), optional
            Of the scene's sound to each demonstration's sound (as in
            :meth:`learn`); with the task-sound regions learned, the selection
            uses them.
        """
        self._check_learned()
        if self.task_sound_regions is not None and sound_dissimilarities is not None:
            d = np.asarray(sound_dissimilarities, dtype=float)[None, :]
            vector = task_sound_vectors(d, self.grouping.labels, self.grouping.n_tasks)[0]
            scores = log_relevance(self.task_sound_regions, np.concatenate([np.asarray(context, float), vector]))
        else:
            scores = log_relevance(self.regions, context)
        t = int(np.argmax(scores))
        return Selection(t, self.tasks[t].framing, scores)

    def policy(self, task: int, episode: int | None = None) -> ILOGMR:
        """ILO-GMR over the data of ``task`` in its framing (II-E), for ``episode``."""
        self._check_learned()
        learned = self.tasks[task]
        rng = self.rng if self.seed is None or episode is None else episode_rng(self.seed, "reproduction", episode)
        return ILOGMR(
            [self.demonstrations[i] for i in learned.members],
            learned.framing,
            self.config.grouping.velocity_weight,
            rng,
            n_neighbours=self.config.n_neighbours,
            n_components=self.config.n_components,
        )
