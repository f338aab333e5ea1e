"""The compiled engine: features, SARSA(lambda), H-hat, credit assignment, combination.

Owns the per-step kernels (:mod:`~tamerbench.engine.features`,
:mod:`~tamerbench.engine.sarsa`, :mod:`~tamerbench.engine.hhat`,
:mod:`~tamerbench.engine.credit`, :mod:`~tamerbench.engine.combine`) and THE episode loop
with its public setup (:mod:`~tamerbench.engine.loop`, also importable as
``tamerbench.run``: ``prepare``, ``execute``, ``run``, the step API). May import:
:mod:`tamerbench.trainers`, :mod:`tamerbench.tasks`, :mod:`tamerbench.oracles`,
:mod:`tamerbench.spec` and :mod:`tamerbench.base`; never the harness or the report.
"""
