"""The harness: study files, execution (serial or Ray), the results store, progress.

Owns :mod:`~tamerbench.harness.study` (study files to RunSpecs, ``validate``),
:mod:`~tamerbench.harness.execute` (with :mod:`~tamerbench.harness.child`, the serial
backend's child process), :mod:`~tamerbench.harness.results` (also importable as
``tamerbench.results``) and :mod:`~tamerbench.harness.progress`. May import the engine
(only through ``tamerbench.engine.loop``'s public functions), the schema and the base;
never the report.
"""
