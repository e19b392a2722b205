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
* :mod:`~imitlang.learning.multitask_learner`: :class:`Learner`, which holds them together, and its variants.
"""
