"""Compiled (Numba) hot paths: the sampled-data closed loop, batches of runs, a compiled controller step.

* :func:`simulate_compiled` — one sampled-time run, the same signals as :func:`teleadapt.sim.run.simulate`;
* :func:`run_batch` — many runs of one scenario's structure advanced together, in parallel over cores;
* :class:`CompiledSampledPEB` — :class:`teleadapt.control.sampled.SampledPEB` with a compiled ``step``.

See :mod:`teleadapt.fast.codegen` for how the kernels are generated and cached.
"""

from .engine import (
    BATCH_METRICS,
    BatchJob,
    as_sampled,
    prepare_batch,
    run_batch,
    simulate_compiled,
)

__all__ = ["BATCH_METRICS", "BatchJob", "as_sampled", "prepare_batch", "run_batch", "simulate_compiled"]
