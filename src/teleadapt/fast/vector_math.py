"""``sin`` and ``cos`` that LLVM can vectorise: branch-free arithmetic instead of a call into libm.

Numba compiles ``math.sin`` to a call of the C library's ``sin``; LLVM vectorises such a call only with a
vector math library (Intel's SVML), and the llvmlite wheels have none (``llvmlite.binding.targets.has_svml()``
is False), so a loop over runs that calls ``math.cos`` keeps one scalar call per run.  These are the C
library's algorithm in straight-line form — Cody–Waite reduction by ``pi/2`` in three parts, fdlibm's
minimax polynomials on ``[-pi/4, pi/4]``, the quadrant by selects — so a loop of them becomes vector
code.  Accuracy (tests/fast/test_vector_math.py): within 2**-52 (2.2e-16) of ``math.sin``/``math.cos``, and 2 units
in the last place where the value exceeds 1e-3, for ``|x| <= 1e6`` rad; beyond ``2**20 pi/2`` the
three-part reduction loses digits (libm switches to Payne–Hanek), so these are for angles, not for
arbitrary arguments: there the values stay within [-1, 1] but are not those of libm (a diverging
simulation keeps finite trigonometry, as with libm).  NaN and infinite arguments give NaN.
"""

import numpy as np
from numba import njit

#: pi/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_2t): k * _PIO2_1 is exact for |k| < 2**20.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
_TWO_OVER_PI = 0.6366197723675814
_R_MAX = 1.0  # above pi/4 plus any rounding of the reduction within the range: only garbage is clipped
_X_FINITE = 1.7976931348623157e308  # the largest float: beyond it, +-inf

# fdlibm's __kernel_sin and __kernel_cos coefficients
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@njit(inline="always")
def _quadrant_value(x, shift):
    """``cos(x)`` for ``shift = 0``, ``sin(x) = cos(x - pi/2)`` for ``shift = 3``."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)  # a float (math.floor gives an integer, which overflows)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3  # x - k pi/2, |r| <= pi/4
    r = r if abs(r) <= _R_MAX else (_R_MAX if r > 0.0 else -_R_MAX)  # beyond the range: bounded (NaN stays)
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    q = int(k - 4.0 * np.floor(k * 0.25)) + shift  # k mod 4, exact for any finite k (int(k) overflows)
    v = s if q & 1 else c
    v = -v if (q + 1) & 2 else v
    return v if abs(x) <= _X_FINITE else np.nan


@njit(inline="always")
def cos(x):
    """``cos(x)``, ``x`` [rad]; see the module docstring for the range and accuracy."""
    return _quadrant_value(x, 0)


@njit(inline="always")
def sin(x):
    """``sin(x)``, ``x`` [rad]; see the module docstring for the range and accuracy."""
    return _quadrant_value(x, 3)
