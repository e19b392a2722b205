"""The experiment and its measurements: what the learner is shown, how it is scored, the sweeps and the figures.

* :mod:`~imitlang.evaluation.options`: an experiment's options, and the hearing they ask for;
* :mod:`~imitlang.evaluation.dataset`: a seed's demonstrations and reproduction scenes;
* :mod:`~imitlang.evaluation.experiment`: the whole experiment of one seed (:func:`run_seed`),
  talking to the learner and the robot of :mod:`~imitlang.evaluation.roles`;
* :mod:`~imitlang.evaluation.metrics`, :mod:`~imitlang.evaluation.scoring`,
  :mod:`~imitlang.evaluation.results`: measures, the per-seed record, the summary over seeds;
* :mod:`~imitlang.evaluation.records`: the results records (the JSON files), defined once;
* :mod:`~imitlang.evaluation.oracle`: the label-derived speech ablation;
* :mod:`~imitlang.evaluation.baselines`: other groupings on the same policy differences;
* :mod:`~imitlang.evaluation.sweep`, :mod:`~imitlang.evaluation.bench`,
  :mod:`~imitlang.evaluation.word_identification`, :mod:`~imitlang.evaluation.report`:
  random task sets, timings against the peers, hearing alone, figures from recordings.
"""
