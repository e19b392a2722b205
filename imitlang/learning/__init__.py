"""The learner (paper section II): grouping, framings, task regions, ILO-GMR.

Pure array functions in the paper's terms, with thin stateful classes over
them; nothing here knows the simulated world, the bus or the recordings.

* :mod:`~imitlang.learning.demonstration`: a demonstration's samples and context (II-B);
* :mod:`~imitlang.learning.framing`: the framings, as data (III-A);
* :mod:`~imitlang.learning.policy`: the policy outputs, direction and amplitude (III-A);
* :mod:`~imitlang.learning.grouping`: the membership dynamics and each task's framing (II-C);
* :mod:`~imitlang.learning.selection`, :mod:`~imitlang.learning.sharing`: task regions and relevance (II-D);
* :mod:`~imitlang.learning.gmm`, :mod:`~imitlang.learning.gmr`, :mod:`~imitlang.learning.ilogmr`:
  EM, Gaussian Mixture Regression and its local online form (II-E);
* :mod:`~imitlang.learning.learner`: :class:`Learner`, which holds them together, and its variants.
"""

from .demonstration import Demonstration
from .framing import FRAMINGS, Framing
from .grouping import GroupingConfig, GroupingResult, GroupingState, group, group_incrementally, regroup
from .ilogmr import ILOGMR
from .learner import VARIANTS, Learner, LearnerConfig, learner_config

__all__ = ["Demonstration", "FRAMINGS", "Framing", "GroupingConfig", "GroupingResult", "GroupingState", "group",
           "group_incrementally", "regroup", "ILOGMR", "VARIANTS", "Learner", "LearnerConfig", "learner_config"]
