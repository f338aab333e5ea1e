"""Live training: a person trains the engine's learner in the browser (``tamerbench live``).

The pieces, each owning one concept:

- :mod:`~tamerbench.live.params`: the session's run parameters, from a study file's
  ``[defaults]`` and ``--set`` overrides, validated by :func:`tamerbench.harness.study.parse_study`;
- :mod:`~tamerbench.live.clock`: the mapping of presses (wall time) to the simulated clock;
- :mod:`~tamerbench.live.learner`: the engine's per-step API, driven with the person's presses
  through the replay trainer, so that a session *is* a replay run of its own log;
- :mod:`~tamerbench.live.session`: the stepping thread, the press log and what a session writes;
- :mod:`~tamerbench.live.server`: the local HTTP server (token, message checks, the page).

It uses only the standard library's ``http.server`` besides the package itself.
"""
