"""One generated kernel as a structured record, printed for NumPy (plain Python) and for Numba.

:func:`teleadapt.models.codegen.compile_function` reduces a SymPy matrix to straight-line code: unpack
the arguments into scalars, assign common subexpressions to temporaries, store every entry of the
output.  :class:`Kernel` keeps that structure — not a text — so that each target prints it directly:

* :meth:`Kernel.python_source` — a function on 1-D arrays, ``Y_d(q, qd, qdr, qddr, out=None)``, that
  writes into (or allocates) ``out``: what a :class:`~teleadapt.models.model.SideModel` calls and
  what a reader sees on ``fn.source``;
* :meth:`Kernel.numba_source` — the same statements on one flat float64 buffer at offsets,
  ``k_Y_d(_b, _o_q, _o_qd, _o_qdr, _o_qddr, _o_out)``, pasted into the compiled engine's side modules
  (:mod:`teleadapt.fast.codegen`), the output row-major from ``_o_out``;
* :meth:`Kernel.lanes_source` — the same statements for many runs at once on ``_B[slot, run]``, the run
  index innermost (the SIMD probe of :mod:`teleadapt.bench.simd`);
* :meth:`Kernel.to_json` / :meth:`Kernel.from_json` — plain lists for the kernel cache
  (:mod:`teleadapt.models.cache`).

Expressions are kept as the text of one Python expression each (SymPy's printer with :mod:`math`
functions); names and indices are checked on construction, so a record read from disk prints the
same two forms or is refused with ``ValueError``/``TypeError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["Kernel"]


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.isidentifier():
        raise ValueError(f"kernel {what} must be a Python identifier, got {value!r}")
    return value


def _expression(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value or "\n" in value or "\r" in value:
        raise ValueError(f"kernel {what} must be one line of expression text, got {value!r}")
    return value


def _count(value: Any, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ValueError(f"kernel {what} must be a non-negative integer, got {value!r}")
    return value


def _list(value: Any, what: str, kind: type = list) -> Any:
    if not isinstance(value, kind):
        raise TypeError(f"kernel record: {what} must be a {kind.__name__}, got {type(value).__name__}")
    return value


def _pair(value: Any) -> tuple[Any, Any]:
    if not isinstance(value, list) or len(value) != 2:
        raise ValueError(f"kernel record: expected a pair, got {value!r}")
    return value[0], value[1]


@dataclass(frozen=True)
class Kernel:
    """A generated kernel: ``out[index] = expression`` for every store, after the assignments.

    Attributes
    ----------
    name
        The function's name (``Y_d``); :meth:`numba_source` prefixes it.
    args
        ``(argument name, scalar names)`` in call order: argument ``q`` is a 1-D array whose entries are
        the scalars ``q1, q2, ...`` (an argument may have none: it is accepted and not read).
    shape
        The output's shape: ``(r,)``, ``(r, c)`` or ``(w, r, c)``.
    assignments
        ``(temporary, expression)`` in evaluation order (common subexpressions ``_x..`` and partial
        sums ``_xs..``); an expression reads the scalars and earlier temporaries.
    stores
        ``(index, expression)``: ``out[index] = expression``, ``index`` of ``len(shape)`` entries.
    """

    name: str
    args: tuple[tuple[str, tuple[str, ...]], ...]
    shape: tuple[int, ...]
    assignments: tuple[tuple[str, str], ...]
    stores: tuple[tuple[tuple[int, ...], str], ...]

    def __post_init__(self) -> None:
        _name(self.name, "name")
        for arg, scalars in self.args:
            _name(arg, "argument")
            for s in scalars:
                _name(s, f"scalar of {arg!r}")
        if not 1 <= len(self.shape) <= 3:
            raise ValueError(f"kernel {self.name}: output shape must have 1 to 3 axes, got {self.shape!r}")
        for extent in self.shape:
            _count(extent, "output extent")
        for temp, expr in self.assignments:
            _name(temp, "temporary")
            _expression(expr, f"expression of {temp}")
        for index, expr in self.stores:
            if len(index) != len(self.shape):
                raise ValueError(f"kernel {self.name}: store index {index!r} does not fit the shape {self.shape!r}")
            for i, extent in zip(index, self.shape, strict=True):
                if not 0 <= _count(i, "store index") < extent:
                    raise ValueError(f"kernel {self.name}: store index {index!r} outside the shape {self.shape!r}")
            _expression(expr, f"store {index!r}")

    def flat_index(self, index: tuple[int, ...]) -> int:
        """Row-major position of ``out[index]`` in the flat output."""
        flat = 0
        for i, extent in zip(index, self.shape, strict=True):
            flat = flat * extent + i
        return flat

    @property
    def size(self) -> int:
        """Number of output entries."""
        return math.prod(self.shape)

    def python_source(self) -> str:
        """The kernel as a Python function on 1-D arrays, ``name(arg, ..., out=None)`` returning ``out``."""
        params = ", ".join([a for a, _ in self.args] + ["out=None"])
        lines = [f"def {self.name}({params}):"]
        for arg, scalars in self.args:
            if scalars:
                lines.append(f"    {', '.join(scalars)}, = {arg}")
        lines.append(f"    if out is None:\n        out = np.empty({self.shape!r})")
        lines += [f"    {temp} = {expr}" for temp, expr in self.assignments]
        lines += [f"    out[{', '.join(str(i) for i in index)}] = {expr}" for index, expr in self.stores]
        lines.append("    return out")
        return "\n".join(lines) + "\n"

    def numba_source(self, prefix: str = "k_") -> str:
        """The kernel on one flat float64 buffer: ``prefix + name(_b, _o_arg, ..., _o_out)``.

        Scalar ``i`` of argument ``a`` is read from ``_b[_o_a + i]``; ``out[index]`` is written to
        ``_b[_o_out + flat]``, ``flat`` row-major (:meth:`flat_index`).
        """
        params = ", ".join(["_b"] + [f"_o_{a}" for a, _ in self.args] + ["_o_out"])
        body = [f"    {s} = _b[_o_{arg} + {i}]" for arg, scalars in self.args for i, s in enumerate(scalars)]
        body += [f"    {temp} = {expr}" for temp, expr in self.assignments]
        body += [f"    _b[_o_out + {self.flat_index(index)}] = {expr}" for index, expr in self.stores]
        return "\n".join([f"def {prefix}{self.name}({params}):"] + (body or ["    pass"])) + "\n"

    def lanes_source(self, prefix: str = "kl_", trig: str = "math") -> str:
        """The kernel for many runs at once, the run index innermost: ``prefix + name(_B, _o_arg, ..., _o_out)``.

        ``_B`` is 2-D, ``_B[slot, run]`` (structure of arrays): the statements of :meth:`numba_source`
        with ``_b[o]`` read as ``_B[o, _r]``, inside one loop over the runs ``_r`` — a loop LLVM can
        vectorise across runs.  ``trig = "vector"`` prints ``sin``/``cos`` as
        :mod:`teleadapt.fast.vector_math`'s (imported by the module as ``vector_math``), which vectorise;
        ``"math"`` keeps :mod:`math`'s, one scalar call per run, and the same numbers as :meth:`numba_source`.
        """
        if trig not in ("math", "vector"):
            raise ValueError(f"kernel {self.name}: trig must be 'math' or 'vector', got {trig!r}")

        def expr(text: str) -> str:
            if trig == "vector":  # SymPy prints math.sin( / math.cos( for the two functions
                text = text.replace("math.sin(", "vector_math.sin(").replace("math.cos(", "vector_math.cos(")
            return text

        params = ", ".join(["_B"] + [f"_o_{a}" for a, _ in self.args] + ["_o_out"])
        body = [f"        {s} = _B[_o_{arg} + {i}, _r]" for arg, scalars in self.args for i, s in enumerate(scalars)]
        body += [f"        {temp} = {expr(e)}" for temp, e in self.assignments]
        body += [f"        _B[_o_out + {self.flat_index(index)}, _r] = {expr(e)}" for index, e in self.stores]
        head = [f"def {prefix}{self.name}({params}):", "    for _r in range(_B.shape[1]):"]
        return "\n".join(head + (body or ["        pass"])) + "\n"

    def to_json(self) -> dict:
        """The record as plain dicts, lists, strings and integers (:meth:`from_json` reads it back)."""
        return {
            "name": self.name,
            "args": [[a, list(s)] for a, s in self.args],
            "shape": list(self.shape),
            "assignments": [[t, e] for t, e in self.assignments],
            "stores": [[list(i), e] for i, e in self.stores],
        }

    @classmethod
    def from_json(cls, data: Any) -> Kernel:
        """A record from :meth:`to_json`'s form; ``ValueError``/``TypeError``/``KeyError`` if malformed."""
        fields = _list(data, "record", dict)
        extra = set(fields) - {"name", "args", "shape", "assignments", "stores"}
        if extra:
            raise ValueError(f"unknown fields in a kernel record: {sorted(extra)}")
        return cls(
            name=fields["name"],
            args=tuple((a, tuple(_list(s, "scalars"))) for a, s in map(_pair, _list(fields["args"], "args"))),
            shape=tuple(_list(fields["shape"], "shape")),
            assignments=tuple(map(_pair, _list(fields["assignments"], "assignments"))),
            stores=tuple((tuple(_list(i, "index")), e) for i, e in map(_pair, _list(fields["stores"], "stores"))),
        )
