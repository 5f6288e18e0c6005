"""The result of one run: time, named signals with units, and what produced them."""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "Result",
    "SIGNAL_UNITS",
    "CSV_SIGNALS",
    "FORMATS",
    "force_unit",
    "signal_units",
    "jsonable",
    "check_mat_name",
    "mat_struct_name",
]


def force_unit(task_unit: str) -> str:
    """Unit of a task-space force, the conjugate of the task unit (work ``f . dx`` in J): N for a task in
    metres, ``N m/<unit>`` otherwise (N m/px in image space)."""
    return "N" if task_unit == "m" else f"N m/{task_unit}"


def signal_units(task_unit: str = "m") -> dict[str, str]:
    """Units of every recorded signal (``_m``: master side, ``_s``: slave side) for a task in ``task_unit``
    (``Result.meta["task_unit"]``: m, or px in image space)."""
    u, f = task_unit, force_unit(task_unit)
    return {
        "x_m": u,
        "x_s": u,
        "xd_m": f"{u}/s",
        "xd_s": f"{u}/s",
        "xdd_m": f"{u}/s^2",
        "xdd_s": f"{u}/s^2",
        "q_m": "rad",
        "q_s": "rad",
        "qd_m": "rad/s",
        "qd_s": "rad/s",
        "qdd_m": "rad/s^2",
        "qdd_s": "rad/s^2",
        "tau_m": "N m",
        "tau_s": "N m",
        "f_h": f"{f} (force of the operator on the master, (1), (7))",
        "f_e": f"{f} (force of the slave on the environment, (2), (8); the environment applies -f_e to the slave)",
        "s_m": "rad/s",
        "s_s": "rad/s",
        "theta_hat_md": "see theta_d_names",
        "theta_hat_sd": "see theta_d_names",
        "theta_md": "true value",
        "theta_sd": "true value",
        "theta_hat_mk": u,
        "theta_hat_sk": u,
        "V": "J (Lyapunov function (32))",
        "V_m": "J (33)",
        "V_s": "J (34)",
        "loop_cond": "condition number of the q_ddot algebraic loop (nan: not solved)",
        "received_age_m": "s (age t - t_sent of the slave's message the master stepped with; sampled time)",
        "received_age_s": "s (age t - t_sent of the master's message the slave stepped with; sampled time)",
    }


#: Units of every recorded signal of a task in metres (:func:`signal_units` for other task units).
SIGNAL_UNITS = signal_units("m")

#: Columns written to CSV, in order.
CSV_SIGNALS = (
    "x_m",
    "x_s",
    "f_h",
    "f_e",
    "xd_m",
    "xd_s",
    "q_m",
    "q_s",
    "qd_m",
    "qd_s",
    "tau_m",
    "tau_s",
    "theta_hat_md",
    "theta_hat_mk",
    "theta_hat_sd",
    "theta_hat_sk",
    "V",
    "V_m",
    "V_s",
    "loop_cond",
)

#: Columns written to CSV after :data:`CSV_SIGNALS` where a run has them (sampled runs).
CSV_OPTIONAL_SIGNALS = ("received_age_m", "received_age_s")


#: File formats of :meth:`Result.save` / :meth:`Result.load`, by extension.
FORMATS = ("csv", "parquet", "mat")

#: Schema-metadata key (Parquet) and struct field (MAT) holding the JSON description of a saved result.
_JSON_KEY = "teleadapt"

_MAT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_MAT_NAME_MAX = 31


def check_mat_name(name: str, what: str = "name") -> str:
    """Return ``name`` if MATLAB accepts it as a variable or struct field name (at most 31 characters, an
    ASCII letter first, then letters, digits or ``_``); ValueError naming it and the broken rule otherwise."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"MATLAB {what} {name!r}: must be a non-empty string")
    if len(name) > _MAT_NAME_MAX:
        raise ValueError(f"MATLAB {what} {name!r}: has {len(name)} characters, at most {_MAT_NAME_MAX} allowed")
    if not ("a" <= name[0].lower() <= "z"):
        raise ValueError(f"MATLAB {what} {name!r}: must start with a letter (A-Z, a-z)")
    if not _MAT_NAME.fullmatch(name):
        raise ValueError(f"MATLAB {what} {name!r}: may hold only letters, digits and _")
    return name


#: Characters of a long name that :func:`mat_struct_name` keeps before its hash.
_MAT_PREFIX = 24


def mat_struct_name(name: str) -> str:
    """The MATLAB struct name of a run named ``name`` (``<scenario>_<controller>``): ``name`` itself when it
    has at most 31 characters, else its first 24, ``_`` and the first 6 hexadecimal digits of the SHA-256
    of the whole name (``rehab_experiment_frictionless_baseline_nominal`` ->
    ``rehab_experiment_frictio_<6 hex>``): deterministic, within MATLAB's limit, and different for
    different names; the full names stay in the struct's ``meta`` and in the file's name."""
    import hashlib

    if len(name) <= _MAT_NAME_MAX:
        return name
    return f"{name[:_MAT_PREFIX]}_{hashlib.sha256(name.encode('utf-8')).hexdigest()[:6]}"


def jsonable(value):
    """A JSON-serialisable copy of ``value`` (the policy for ``Result.meta`` in every export): numpy scalars
    become Python scalars, numpy arrays, tuples and lists become lists, sets sorted lists, paths strings,
    mapping keys strings; floats stay floats (nan/inf written as JSON's NaN/Infinity extensions); anything
    else becomes its ``repr`` string (kept readable, not round-tripped)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((jsonable(v) for v in value), key=repr)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return repr(value)


def _mat_value(value, where: str):
    """``value`` (already :func:`jsonable`) as MATLAB sees it: dicts structs (field names checked), lists
    of strings or mixed lists cell arrays, lists of numbers column vectors, None an empty matrix."""
    if isinstance(value, dict):
        return {
            check_mat_name(k, f"field {where}.{k}" if where else "field"): _mat_value(v, f"{where}.{k}")
            for k, v in value.items()
        }
    if value is None:
        return np.zeros((0, 0))
    if isinstance(value, list):
        if value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return np.asarray(value, dtype=float)
        cell = np.empty(len(value), dtype=object)
        for i, v in enumerate(value):
            cell[i] = _mat_value(v, f"{where}[{i}]")
        return cell
    return value


@dataclass(frozen=True)
class Result:
    """One run's recorded signals.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s].
    signals : dict of str to ndarray, shape (T, k)
        Named signals in the units of :attr:`units`: task positions [m] (or [px] in image space), joint
        angles [rad], torques [N m], forces [N], estimates, ``V`` [J].
    meta : dict
        The scenario, controller, parameter names, solver statistics and, for a run that failed,
        ``status = "failed"`` and ``failure = {"time_s", "reason"}``.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def position_error(self) -> np.ndarray:
        """``||x_m - x_s||`` [task unit], shape ``(T,)``."""
        return np.linalg.norm(self.signals["x_m"] - self.signals["x_s"], axis=1)

    @property
    def units(self) -> dict[str, str]:
        """Units of the signals, in this run's task unit (``meta["task_unit"]``, m when absent)."""
        return signal_units(self.meta.get("task_unit", "m"))

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Flat column names (``x_m_1``, ``x_m_2``, ..., scalars unsuffixed) and the data matrix."""
        names, blocks = ["t"], [self.t[:, None]]
        for key in CSV_SIGNALS + tuple(k for k in CSV_OPTIONAL_SIGNALS if k in self.signals):
            data = self.signals[key]
            names += [key] if data.shape[1] == 1 else [f"{key}_{i + 1}" for i in range(data.shape[1])]
            blocks.append(data)
        return names, np.hstack(blocks)

    def to_csv(self, path: str | Path) -> Path:
        """Write all :data:`CSV_SIGNALS` atomically (a temporary file renamed into place)."""
        path = Path(path)
        names, data = self.columns()
        tmp = path.with_name(f".{path.name}.partial")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(names)
            for row in data:
                writer.writerow([repr(float(v)) for v in row])
        os.replace(tmp, path)
        return path

    # -- export -------------------------------------------------------------------------------
    def layout(self) -> list[tuple[str, list[str]]]:
        """Every signal with its flat column names (as :meth:`columns` names them): the CSV signals first,
        in :data:`CSV_SIGNALS` order, then the others in recording order."""
        order = [k for k in CSV_SIGNALS if k in self.signals] + [k for k in self.signals if k not in CSV_SIGNALS]
        out = []
        for key in order:
            k = self.signals[key].shape[1]
            out.append((key, [key] if k == 1 else [f"{key}_{i + 1}" for i in range(k)]))
        return out

    def _description(self) -> dict:
        """What a file keeps beside the numbers: units (per signal and per column), parameter names, meta."""
        units = {"time": "s", **{k: u for k, u in self.units.items() if k in self.signals}}
        units.update({k: "" for k in self.signals if k not in units})  # no unit on record
        layout = self.layout()
        return {
            "signals": {key: self.signals[key].shape[1] for key, _ in layout},
            "units": units,
            "column_units": {"time": "s", **{c: units[key] for key, cols in layout for c in cols}},
            "parameters": self.parameter_names(),
            "meta": jsonable(self.meta),
        }

    def parameter_names(self) -> dict[str, list[str]]:
        """Names of the entries of every parameter signal (``theta_hat_md`` -> ``meta["theta_md_names"]``)."""
        out = {}
        for key in self.signals:
            m = re.fullmatch(r"theta(?:_hat)?_([ms])([dk])", key)
            if m:
                names = self.meta.get(f"theta_{m[1]}{m[2]}_names" if m[2] == "d" else "theta_k_names")
                if names is not None:
                    out[key] = [str(n) for n in names]
        return out

    def to_pandas(self):
        """A ``pandas.DataFrame`` in python-control's ``TimeResponseData.to_pandas`` layout: a ``time``
        column, then one column per signal component (``x_m_1``, ``x_m_2``, ..., scalars unsuffixed; every
        signal, :meth:`layout` order). ``attrs`` hold ``units`` (per column), ``signal_units``,
        ``parameters`` (names of the entries of the parameter signals), ``signals`` (columns per signal) and
        ``meta`` (a JSON-serialisable copy, see :func:`jsonable`)."""
        import pandas as pd

        desc = self._description()
        data = {"time": np.asarray(self.t, dtype=float)}
        for key, cols in self.layout():
            block = self.signals[key]
            data.update({c: block[:, i] for i, c in enumerate(cols)})
        df = pd.DataFrame(data)
        df.attrs.update(
            units=desc["column_units"],
            signal_units=desc["units"],
            parameters=desc["parameters"],
            signals={key: cols for key, cols in self.layout()},
            meta=desc["meta"],
        )
        return df

    def save(self, path: str | Path, name: str | None = None) -> Path:
        """Write this result by the extension of ``path``: ``.csv`` (:meth:`to_csv`: the CSV signals, no
        units or meta), ``.parquet`` (every signal, a ``time`` column and one per component, units,
        parameter names and meta as JSON in the schema metadata under ``teleadapt``) or ``.mat`` (MATLAB v5:
        one struct ``name``, default :meth:`mat_name`, with ``time``, one field per signal shaped
        ``(T, k)``, ``units``, ``parameters`` and ``meta`` sub-structs and a ``teleadapt`` JSON string that
        :meth:`load` reads). Atomic: a temporary file renamed into place."""
        path = Path(path)
        fmt = _format_of(path)
        if fmt == "csv":
            return self.to_csv(path)
        tmp = path.with_name(f".{path.name}.partial")
        try:
            if fmt == "parquet":
                self._write_parquet(tmp)
            else:
                self._write_mat(tmp, name)
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path

    def mat_name(self) -> str:
        """The MATLAB struct name of this run, ``<scenario>_<controller>`` shortened by :func:`mat_struct_name`
        when longer than 31 characters, checked (ValueError if invalid)."""
        scenario, controller = self.meta.get("scenario"), self.meta.get("controller")
        name = f"{scenario}_{controller}" if scenario and controller else "result"
        return check_mat_name(mat_struct_name(name), "struct name")

    def _write_parquet(self, path: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        names, arrays = ["time"], [pa.array(np.asarray(self.t, dtype=float))]
        for key, cols in self.layout():
            block = self.signals[key]
            names += cols
            arrays += [pa.array(np.ascontiguousarray(block[:, i])) for i in range(len(cols))]
        table = pa.Table.from_arrays(arrays, names=names)
        table = table.replace_schema_metadata({_JSON_KEY: json.dumps(self._description())})
        pq.write_table(table, path)

    def _write_mat(self, path: Path, name: str | None) -> None:
        import scipy.io

        name = self.mat_name() if name is None else check_mat_name(name, "struct name")
        desc = self._description()
        struct: dict = {"time": np.asarray(self.t, dtype=float)}
        for key in desc["signals"]:
            check_mat_name(key, f"field {name}.{key}")
            if key in ("time", "units", "parameters", "meta", _JSON_KEY):
                raise ValueError(f"MATLAB field {name}.{key}: the name is reserved for the struct's own fields")
            struct[key] = np.asarray(self.signals[key], dtype=float)
        struct["units"] = _mat_value(desc["units"], f"{name}.units")
        struct["parameters"] = _mat_value(desc["parameters"], f"{name}.parameters")
        struct["meta"] = _mat_value(desc["meta"], f"{name}.meta")
        struct[_JSON_KEY] = json.dumps(desc)
        with open(path, "wb") as fh:
            scipy.io.savemat(fh, {name: struct}, oned_as="column", format="5")

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Read a file :meth:`save` wrote (by extension) back into a Result. ``.csv`` gives the CSV signals
        and an empty ``meta`` (a CSV keeps neither units nor meta); ``.parquet`` and ``.mat`` give every
        signal and ``meta`` as :func:`jsonable` made it."""
        path = Path(path)
        fmt = _format_of(path)
        if fmt == "csv":
            return cls._read_csv(path)
        if fmt == "parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            desc = json.loads((table.schema.metadata or {})[_JSON_KEY.encode()])
            t = table.column("time").to_numpy()
            signals, i = {}, 1
            for key, k in desc["signals"].items():
                cols = table.column_names[i : i + k]
                signals[key] = (
                    np.column_stack([table.column(c).to_numpy() for c in cols]) if k else np.zeros((t.size, 0))
                )
                i += k
            return cls(t, signals, desc["meta"])
        import scipy.io

        doc = {k: v for k, v in scipy.io.loadmat(path, simplify_cells=True).items() if not k.startswith("__")}
        if len(doc) != 1:
            raise ValueError(f"{path}: expected one struct (one run), found {sorted(doc)}")
        struct = next(iter(doc.values()))
        desc = json.loads(struct[_JSON_KEY])
        t = np.atleast_1d(np.asarray(struct["time"], dtype=float))
        signals = {key: np.asarray(struct[key], dtype=float).reshape(t.size, k) for key, k in desc["signals"].items()}
        return cls(t, signals, desc["meta"])

    @classmethod
    def _read_csv(cls, path: Path) -> Result:
        """The CSV :meth:`to_csv` wrote; a ValueError naming ``path`` and the line for a file cut short (no
        final newline: the last row may have lost digits or fields), a row whose field count is not the
        header's, or a field that is not a number.  (The file records no row count to check against.)"""
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
        if not text:
            raise ValueError(f"{path}: empty, not a teleadapt CSV")
        if not text.endswith("\n"):
            raise ValueError(
                f"{path}: line {text.count(chr(10)) + 1}: truncated (the file does not end with a newline, so its "
                "last row was cut short)"
            )
        rows = list(csv.reader(io.StringIO(text)))
        header, body = rows[0], rows[1:]
        if not header or header[0] != "t":
            raise ValueError(f"{path}: not a teleadapt CSV (the first column is {header[:1]}, expected 't')")
        data = np.empty((len(body), len(header)))
        for i, row in enumerate(body):  # line i + 2: one row per line, the header on line 1
            if len(row) != len(header):
                raise ValueError(
                    f"{path}: line {i + 2}: has {len(row)} fields, the header has {len(header)} (a truncated or "
                    "damaged row)"
                )
            try:
                data[i] = [float(v) for v in row]
            except ValueError:
                bad = next(v for v in row if not _is_float(v))
                raise ValueError(f"{path}: line {i + 2}: {bad!r} is not a number") from None
        groups: dict[str, list[int]] = {}
        for j, col in enumerate(header[1:], start=1):
            m = re.fullmatch(r"(.+)_(\d+)", col)
            key = m[1] if m and col not in SIGNAL_UNITS else col
            if m and col not in SIGNAL_UNITS and int(m[2]) != len(groups.get(key, [])) + 1:
                raise ValueError(f"{path}: column {col!r} is out of order")
            groups.setdefault(key, []).append(j)
        return cls(data[:, 0].copy(), {key: data[:, idx].copy() for key, idx in groups.items()}, {})


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _format_of(path: Path) -> str:
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(
            f"{path}: unknown format {path.suffix or '(no extension)'!r}; use one of "
            + ", ".join(f".{f}" for f in FORMATS)
        )
    return fmt
