"""Reading scenario files and writing results.

- :mod:`lieswarm.io.schema`: the file's tables and types, and their error messages;
- :mod:`lieswarm.io.checks`: the meaning of the values, one checker per section;
- :mod:`lieswarm.io.scenario`: :func:`~lieswarm.io.scenario.load_scenario` and the
  :class:`~lieswarm.io.scenario.Scenario` it returns, and TOML written back;
- :mod:`lieswarm.io.outputs`: ``summary.json``, ``trajectory.csv``, ``solution.npz`` and
  ``alternatives.json``.
"""
