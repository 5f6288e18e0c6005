"""Numba modules generated from a :class:`~teleadapt.models.model.SideModel`'s kernels.

The model compiler (:mod:`teleadapt.models.codegen`) keeps every kernel as a structured record
(:class:`~teleadapt.models.kernel.Kernel`: arguments, output shape, assignments, stores) and loads its
plain-Python form on 1-D arrays, ``Y_d(q, qd, qdr, qddr, out)``.  For compiled code the same record is
printed to read its inputs from, and write its output into, **one flat float64 buffer** at given
offsets (:meth:`Kernel.numba_source <teleadapt.models.kernel.Kernel.numba_source>`)::

    def k_Y_d(_b, _o_q, _o_qd, _o_qdr, _o_qddr, _o_out):
        q1 = _b[_o_q + 0]
        ...
        _b[_o_out + 3] = ...            # out[0, 3], row-major

One buffer per side holds that side's configuration, controller state, workspace and plant state
(:mod:`teleadapt.fast.side_template`), so a compiled step passes a single array and offsets that are
compile-time constants — no array views, no allocation.

Modules are written as real files in ``<kernel cache>/numba/`` and every function in them is compiled
with ``numba.njit(cache=True)``: Numba's own on-disk cache then makes a second process start in well
under a second.  A module's name is the SHA-256 of its text, so an edit of a template, a kernel or the
Numba version gives a new module, never a stale one.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

from ..models import cache as kernel_cache
from ..models.model import _KERNELS as SIDE_KERNELS
from .layout import dimensions, layout_source, metrics_source

__all__ = ["KERNELS", "load_module", "loop_module_source", "module_dir", "side_module_source"]

#: Kernels a side module needs (a side model's, less M_q, C_q, G_q of the robot alone), in the side model's order.
KERNELS = tuple(k for k in SIDE_KERNELS if k not in ("M_q", "C_q", "G_q"))


def chain_kernels(side) -> str:
    """The kernels of a side built by recursive Newton-Euler (:mod:`teleadapt.models.numeric_chain`): its
    arrays as module constants and one call of :mod:`teleadapt.models.rnea` per kernel, on buffer slices;
    every call's scratch is the buffer's ``rnea_work`` slot (kernels run one after another, never nested)."""
    from ..models import rnea
    from ..models.numeric_chain import kernel_shapes
    from ..models.rnea import ENTRY_POINTS

    arrays = side.chain_arrays
    sizes = {"q": "N", "qd": "N", "qdr": "N", "qddr": "N", "p": "NP", "theta_k": "W"}
    # Numba's cache of a kernel holds the compiled code of the rnea functions it calls but is invalidated
    # by changes of this module only: the hash of rnea's source, in the text, names a new module instead
    digest = hashlib.sha256(Path(rnea.__file__).read_bytes()).hexdigest()[:16]
    lines = [f"# teleadapt.models.rnea {digest}", "from teleadapt.models import rnea as _rnea", ""]
    for name, value in arrays._asdict().items():
        a = np.asarray(value)
        dtype = "np.int64" if a.dtype.kind == "i" else "np.float64"
        lines.append(f"_A_{name} = np.array({a.ravel().tolist()!r}, dtype={dtype}).reshape({a.shape})")
    shapes = kernel_shapes(side.n, side.m, side.p_d, side.w)
    for kernel in KERNELS:
        fn, fields, inputs = ENTRY_POINTS[kernel]
        names = list(dict.fromkeys(a for a in inputs if isinstance(a, str)))
        size = int(np.prod(shapes[kernel]))
        call = [f"_A_{f}" for f in fields]
        call += [f"_b[_o_{a}:_o_{a} + {sizes[a]}]" if isinstance(a, str) else str(a) for a in inputs]
        call += [f"_b[_o_out:_o_out + {size}]", "_b[RNEA_W:RNEA_W + RW]"]
        params = ", ".join(["_b"] + [f"_o_{a}" for a in names] + ["_o_out"])
        lines += [
            "",
            "",
            f"def k_{kernel}({params}):",
            f"    _rnea.{getattr(fn, '__name__', kernel)}({', '.join(call)})",
        ]
    lines += [
        "",
        "",
        "FUSED_TASK = True",
        "",
        "",
        "def k_Y_d_apply(_b, _o_q, _o_qd, _o_qdr, _o_qddr, _o_theta, _o_s, _o_tau, _o_grad):",
        "    _rnea.regressor_apply(_A_rot, _A_trans, _A_axis, _A_gvec, _A_task, _A_tool0, _A_tool_k, _A_sigma, "
        "_A_mono, _A_cols, _A_iw, _b[_o_q:_o_q + N], _b[_o_qd:_o_qd + N], _b[_o_qdr:_o_qdr + N], "
        "_b[_o_qddr:_o_qddr + N], _b[_o_theta:_o_theta + PD], _b[_o_s:_o_s + N], _b[_o_tau:_o_tau + N], "
        "_b[_o_grad:_o_grad + PD], _b[RNEA_W:RNEA_W + RW])",
        "",
        "",
        "def k_task_k(_b, _o_q, _o_qd, _o_theta_k, _o_J, _o_J_dot, _o_basis):",
        "    _rnea.task_k(_A_rot, _A_trans, _A_axis, _A_task, _A_tool0, _A_tool_k, _b[_o_q:_o_q + N], "
        "_b[_o_qd:_o_qd + N], _b[_o_theta_k:_o_theta_k + W], _b[_o_J:_o_J + MT * N], "
        "_b[_o_J_dot:_o_J_dot + MT * N], _b[_o_basis:_o_basis + W * MT * N], _b[RNEA_W:RNEA_W + RW])",
        "",
        "",
        "def k_bias(_b, _o_q, _o_qd, _o_p, _o_out):",
        "    _rnea.dynamics(_A_rot, _A_trans, _A_axis, _A_gvec, _A_task, _A_tool0, _A_tool_p, _A_pi_p, _A_inter, "
        "_A_sigma, _A_iw, 3, 0, _b[_o_q:_o_q + N], _b[_o_qd:_o_qd + N], _b[_o_p:_o_p + NP], _b[_o_out:_o_out + N], "
        "_b[RNEA_W:RNEA_W + RW])",
    ]
    return "\n".join(lines) + "\n"


#: The side template's fused kernels where a model has none (its kernels are called one by one instead).
_NO_FUSED_TASK = """

FUSED_TASK = False


def k_task_k(_b, _o_q, _o_qd, _o_theta_k, _o_J, _o_J_dot, _o_basis):
    pass


def k_Y_d_apply(_b, _o_q, _o_qd, _o_qdr, _o_qddr, _o_theta, _o_s, _o_tau, _o_grad):
    pass


def k_bias(_b, _o_q, _o_qd, _o_p, _o_out):
    pass
"""


def _template(name: str) -> str:
    """A template's text from its first ``# --- template ---`` marker on (imports above it are for readers)."""
    text = (Path(__file__).parent / name).read_text(encoding="utf-8")
    marker = "# --- template ---\n"
    return text[text.index(marker) + len(marker) :]


_HEADER = '''"""Generated by teleadapt.fast from {what}; do not edit (the file name is the hash of its text)."""
import math

import numpy as np
from numba import njit, prange

'''


def _kernel_record(side, name: str):
    """The :class:`~teleadapt.models.kernel.Kernel` of ``side``'s kernel ``name`` (``fn.kernel``)."""
    kernel = getattr(getattr(side, name), "kernel", None)
    if kernel is None:
        raise TypeError(
            f"the {side.kind} model of {side.robot}: kernel {name} has no record (.kernel) to print for Numba; "
            "kernels come from teleadapt.models.codegen.compile_function"
        )
    return kernel


def rnea_work_size(side) -> int:
    """Numbers of scratch the kernels of ``side`` take (the ``rnea_work`` slot): 0 but on the RNEA path."""
    if side.method != "rnea":
        return 0
    from ..models.rnea import work_size

    a = side.chain_arrays
    return work_size(a.rot.shape[0], a.task.shape[0], a.mono.shape[0])


def side_module_source(side) -> str:
    """Text of the Numba module of one side: its dimensions, kernels and the side template."""
    rw = rnea_work_size(side)
    dims = (
        f"N = {side.n}\nMT = {side.m}\nPD = {side.p_d}\nW = {side.w}\nNP = {len(side.parameter_names)}\n"
        f"RW = {rw}\nROBOT = {side.robot!r}\nKIND = {side.kind!r}\n\n"
    ) + layout_source(dimensions(side.n, side.m, side.p_d, side.w, len(side.parameter_names), rw))
    if side.method == "rnea":
        kernels, lanes = chain_kernels(side), "\n\nLANES = False\n"
    else:
        kernels = "\n\n".join(_kernel_record(side, k).numba_source() for k in KERNELS) + _NO_FUSED_TASK
        lanes = _lanes_source(side)
    return (
        _HEADER.format(what=f"the {side.kind} model of {side.robot}")
        + dims
        + kernels
        + "\n\n"
        + _template("side_template.py")
        + lanes
        + _jit_footer()
    )


def _lanes_source(side) -> str:
    """The plant for many runs at once (:mod:`teleadapt.fast.lanes_template`), from the kernel records."""
    from . import vector_math

    # Numba's cache notices changes of this module's own file only, and vector_math is compiled in
    digest = hashlib.sha256(Path(vector_math.__file__).read_bytes()).hexdigest()[:16]
    kernels = "\n\n".join(_kernel_record(side, k).lanes_source("kl_", "vector") for k in ("M", "C", "G"))
    head = f"\n\n# teleadapt.fast.vector_math {digest}\nLANES = True\n\n\n"
    return head + kernels + "\n\n" + _template("lanes_template.py")


def loop_module_source(master_module: str, slave_module: str) -> str:
    """Text of the Numba module that runs a master module against a slave module."""
    imports = f"import {master_module} as SM\nimport {slave_module} as SS\n\n" + metrics_source()
    return (
        _HEADER.format(what=f"{master_module} and {slave_module}")
        + imports
        + _template("loop_template.py")
        + _jit_footer()
    )


def _jit_footer() -> str:
    return """

_PYTHON_ONLY = {"_jit_all"}
_INLINE = globals().get("INLINE", ())


def _jit_all():
    for _name, _fn in list(globals().items()):
        if callable(_fn) and getattr(_fn, "__module__", None) == __name__ and _name not in _PYTHON_ONLY:
            _opts = dict(cache=True, error_model="numpy")
            if getattr(_fn, "parallel", False):
                _opts["parallel"] = True
            if _name in _INLINE:
                _opts["inline"] = "always"
            globals()[_name] = njit(**_opts)(_fn)


_jit_all()
"""


_TMP_DIR: Path | None = None


def module_dir() -> Path:
    """Where generated modules live: ``<kernel cache>/numba``, or a per-process temp dir with the cache off."""
    global _TMP_DIR
    if kernel_cache.enabled():
        return kernel_cache.cache_dir() / "numba"
    if _TMP_DIR is None:
        _TMP_DIR = Path(tempfile.mkdtemp(prefix="teleadapt-numba-"))
    return _TMP_DIR


def module_name(kind: str, text: str) -> str:
    h = hashlib.sha256(text.encode("utf-8"))
    h.update(numba.__version__.encode())
    return f"tl_{kind}_{h.hexdigest()[:20]}"


def load_module(kind: str, text: str):
    """Write ``text`` as a module (once; atomically) and import it; returns the module object."""
    name = module_name(kind, text)
    if name in sys.modules:
        return sys.modules[name]
    folder = module_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".partial")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))  # the loop module imports its side modules by name
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path} as a module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module
