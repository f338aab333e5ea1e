"""The report stage: per-run statistics, claims, figures and the rendered report.

``stats`` holds pure functions on arrays and frames, ``claims`` the comparisons,
Holm families and the full-success test, ``figures`` only draws, and ``render``
writes ``report.md``, ``report.html`` and ``figures/`` (``tamerbench report``).
"""
