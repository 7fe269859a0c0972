"""``bruce-drake sweep``: robustness studies over many simulations, on Dask.

A sweep file (:mod:`~bruce_drake.sweep.spec`) names a base scenario, grid
and random axes over its keys and the derived studies (``max_push``,
``monte_carlo``); :mod:`~bruce_drake.sweep.points` resolves them into
samples, each a pure function of its scenario and seed
(:mod:`~bruce_drake.sweep.sample`); :mod:`~bruce_drake.sweep.engine` runs
them on a Dask cluster with a cache; :mod:`~bruce_drake.sweep.report`
writes the table, the plots and ``index.html``. :func:`~bruce_drake.sweep.study.run_sweep` is all
of it in one call. This module imports nothing, so that a sample's
process starts without Drake unless its function needs it.
"""
