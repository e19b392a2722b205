"""imitlang: unsupervised multi-task imitation learning with language as context.

The reference implementation of Cederborg and Oudeyer, "Imitation learning of
motor primitives and language bootstrapping in robots": a learner groups
unlabeled demonstrations into tasks, finds each task's framing and whether
speech triggers it, then reproduces the right task with local Gaussian
Mixture Regression (ILO-GMR).

The package by layer, each importing only the layers above it in this list:

* :mod:`imitlang.numerics`: compiled fast paths, random streams, clustering;
* :mod:`imitlang.learning`: the learner (paper section II);
* :mod:`imitlang.speech`: hearing, from waveforms to speech vectors (II-A);
* :mod:`imitlang.world`: the simulated table, tasks, demonstrator's hand and robot (III);
* :mod:`imitlang.io`: messages, Rerun recordings, files of demonstrations, a person's drawings;
* :mod:`imitlang.evaluation`: the experiment, its scores, sweeps, benchmarks and figures;
* :mod:`imitlang.services`: the role processes over Zenoh, and the teaching page;
* :mod:`imitlang.cli`: the ``imitlang`` command.

The names below are the public API, re-exported here from their modules
when first used, so that ``import imitlang`` (which every command and role
process does first) loads nothing until a name is asked for.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Each public name and the module it lives in.
_EXPORTS = {
    "Demonstration": "imitlang.learning.demonstration",
    "FRAMINGS": "imitlang.learning.framing",
    "Framing": "imitlang.learning.framing",
    "GroupingConfig": "imitlang.learning.grouping",
    "GroupingResult": "imitlang.learning.grouping",
    "group": "imitlang.learning.grouping",
    "group_incrementally": "imitlang.learning.grouping",
    "regroup": "imitlang.learning.grouping",
    "ILOGMR": "imitlang.learning.ilogmr",
    "Learner": "imitlang.learning.multitask_learner",
    "LearnerConfig": "imitlang.learning.multitask_learner",
    "VARIANTS": "imitlang.learning.multitask_learner",
    "learner_config": "imitlang.learning.multitask_learner",
    "SeedStreams": "imitlang.numerics.seeds",
    "AudioHearing": "imitlang.speech.hearing",
    "SpeechEncoder": "imitlang.speech.prototypes",
    "Scenario": "imitlang.world.scenario",
    "TaskSpec": "imitlang.world.scenario",
    "load_scenario": "imitlang.world.scenario",
    "builtin_scenarios": "imitlang.world.scenario",
    "random_scenario": "imitlang.world.random_scenario",
    "SimulatedRobot": "imitlang.world.simulated_robot",
    "Episode": "imitlang.world.control",
    "reproduce": "imitlang.world.control",
    "read_demonstrations": "imitlang.io.demonstration_files",
    "load": "imitlang.io.recording",
    "Recorder": "imitlang.io.recording",
    "RecordedRun": "imitlang.io.recording",
    "OracleHearing": "imitlang.evaluation.oracle",
    "make_hearing": "imitlang.evaluation.setup",
    "make_demonstrations": "imitlang.evaluation.dataset",
    "make_scenes": "imitlang.evaluation.dataset",
    "run_seed": "imitlang.evaluation.experiment",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'imitlang' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
