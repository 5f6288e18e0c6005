"""``teleadapt bench``: compiled paths against the NumPy reference (see :mod:`teleadapt.bench.suite`)."""
