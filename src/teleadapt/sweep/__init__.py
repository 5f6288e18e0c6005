"""Monte Carlo / grid sweeps of a scenario on a Dask cluster: ``teleadapt sweep``.

* :mod:`.spec` -- ``--vary NAME=SPEC`` and the layout of the runs;
* :mod:`.evaluate` -- the metrics of a batch of runs (the only part that touches the simulator);
* :mod:`.store` -- the output folder: manifest, one Parquet part per finished chunk, the final table;
* :mod:`.runner` -- the Dask client (embedded cluster or ``--scheduler``) and the chunk tasks;
* :mod:`.summary` -- ``summary.md`` and ``summary.png``;
* :mod:`.cli` -- the ``sweep`` sub-command.
"""

from .evaluate import METRICS
from .spec import SweepError, make_plan, parse_vary

__all__ = ["METRICS", "SweepError", "make_plan", "parse_vary"]
