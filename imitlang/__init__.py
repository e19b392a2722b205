"""imitlang: unsupervised multi-task imitation learning with language as context.

The reference implementation of Cederborg and Oudeyer, "Imitation learning of
motor primitives and language bootstrapping in robots": a learner groups
unlabeled demonstrations into tasks, finds each task's framing and whether
speech triggers it, then reproduces the right task with local Gaussian
Mixture Regression (ILO-GMR).
"""

__version__ = "0.1.0"
