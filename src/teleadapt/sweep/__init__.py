"""Monte Carlo / grid sweeps of a scenario on a Dask cluster: ``teleadapt sweep``.

* :mod:`.spec` -- ``--vary NAME=SPEC`` and the layout of the runs;
* :mod:`.evaluate` -- the metrics of a batch of runs (the only part that touches the simulator);
* :mod:`.store` -- the output folder: manifest, one Parquet part per finished chunk, the final table;
* :mod:`.runner` -- the Dask client (embedded cluster or ``--scheduler``) and the chunk tasks;
* :mod:`.summary` -- ``summary.md`` and ``summary.png``;
* :mod:`.cli` -- the ``sweep`` sub-command.

Nothing is imported here, so that building the ``teleadapt`` command line stays cheap (the simulator and
Numba load only when a sweep runs).
"""
