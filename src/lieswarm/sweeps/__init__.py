"""Sweeps: many solves of one scenario (a grid of its values) or of random teams, on Dask, stored in SQLite.

:mod:`~lieswarm.sweeps.spec` reads the sweep file and lists its points, :mod:`~lieswarm.sweeps.store`
keeps the runs (SQLite and one folder per run), :mod:`~lieswarm.sweeps.teams` draws random teams and
:mod:`~lieswarm.sweeps.run` solves the points on a Dask cluster. See ``docs/sweeps.md``.
"""
