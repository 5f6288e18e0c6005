"""Turn SymPy matrices into plain numeric Python functions.

Each generated function takes 1-D float arrays (one per argument group, e.g. ``q``, ``qd``, ``p``),
unpacks them into scalars, evaluates common subexpressions once (``sympy.cse``) with :mod:`math`
scalar operations, and writes into a preallocated ``out`` array when one is given.  The code is built
as a :class:`~teleadapt.models.kernel.Kernel` record (arguments, output shape, assignments, stores),
kept on the function (``fn.kernel``): the kernel cache stores it and the compiled engine prints its
Numba form from it.  Its Python text is on ``fn.source``, so that a reader can see exactly what is
evaluated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .kernel import Kernel

__all__ = ["Kernel", "compile_function", "load_function", "load_kernel"]


class _Printer(PythonCodePrinter):
    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 1 < int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "*".join([b] * int(exp))
        return super()._print_Pow(expr, rational=rational)


#: Sums longer than this are written as partial sums on lines of their own: Python's compiler recurses once
#: per ``+`` of a line, and the symbolic model of a 6-joint chain with uncertain translations has sums of
#: thousands of terms (a RecursionError at compile time, measured on a UR5).
_CHUNK = 64


def _split_sums(expr, new_temp):
    """``expr`` with every sum of more than :data:`_CHUNK` terms split into partial sums (``new_temp(e)``
    writes ``e`` to a temporary and returns its symbol)."""
    if not expr.args:
        return expr
    args = [_split_sums(a, new_temp) for a in expr.args]
    if expr.is_Add and len(args) > _CHUNK:
        while len(args) > _CHUNK:
            args = [new_temp(sp.Add(*args[i : i + _CHUNK], evaluate=False)) for i in range(0, len(args), _CHUNK)]
        return sp.Add(*args, evaluate=False)
    if any(a is not b for a, b in zip(args, expr.args, strict=True)):
        return expr.func(*args, evaluate=False)
    return expr


def compile_function(
    name: str,
    args: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[sp.Matrix] | sp.Matrix,
):
    """Compile ``outputs`` (one matrix, or a stack of equally shaped matrices) into a function.

    Parameters
    ----------
    name
        Python name of the generated function.
    args
        ``(argument_name, symbols)`` pairs, in call order; each argument is a 1-D array whose entries
        are the values of ``symbols``.
    outputs
        A matrix of shape ``(r, c)`` (result shape ``(r, c)``; a column vector gives shape ``(r,)``), or a
        sequence of ``w`` such matrices (result shape ``(w, r, c)``).
    """
    stacked = not isinstance(outputs, sp.MatrixBase)
    mats: list[sp.Matrix] = list(outputs) if stacked else [outputs]
    r, c = mats[0].shape
    vector = (not stacked) and c == 1
    shape = (len(mats), r, c) if stacked else ((r,) if vector else (r, c))

    flat, index = [], []
    for k, mat in enumerate(mats):
        for i in range(r):
            for j in range(c):
                flat.append(mat[i, j])
                index.append((k, i, j))
    replacements, reduced = sp.cse(flat, symbols=sp.numbered_symbols("_x"), optimizations="basic")
    printer = _Printer({"fully_qualified_modules": True, "standard": "python3"})

    assignments: list[tuple[str, str]] = []
    temps = iter(sp.numbered_symbols("_xs"))

    def new_temp(e: sp.Expr) -> sp.Symbol:
        t = next(temps)
        assignments.append((str(t), printer.doprint(e)))
        return t

    for sym, expr in replacements:
        expr = _split_sums(expr, new_temp)
        assignments.append((str(sym), printer.doprint(expr)))
    reduced = [_split_sums(e, new_temp) for e in reduced]
    stores = []
    for (k, i, j), expr in zip(index, reduced, strict=True):
        target = (k, i, j) if stacked else ((i,) if vector else (i, j))
        stores.append((target, printer.doprint(sp.Float(expr) if expr.is_Number else expr)))
    kernel = Kernel(
        name=name,
        args=tuple((arg, tuple(str(s) for s in syms)) for arg, syms in args),
        shape=shape,
        assignments=tuple(assignments),
        stores=tuple(stores),
    )
    return load_kernel(kernel)


def load_kernel(kernel: Kernel):
    """The Python function of ``kernel`` (from :func:`compile_function`, or read from the kernel cache),
    with the record on ``fn.kernel`` and its text on ``fn.source``."""
    fn = load_function(kernel.name, kernel.python_source())
    fn.kernel = kernel
    return fn


def load_function(name: str, source: str):
    """Execute the text of a generated function ``name`` (:meth:`Kernel.python_source`); its text on ``fn.source``."""
    namespace: dict[str, Any] = {"math": math, "np": np}
    exec(compile(source, f"<teleadapt generated {name}>", "exec"), namespace)  # running generated code is the point
    fn = namespace[name]
    fn.source = source
    return fn
