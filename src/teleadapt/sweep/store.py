"""The output folder of a sweep: its identity, the finished chunks, and the combined table.

Layout of ``DIR``::

    manifest.json             identity (what was asked for) and status: "running" or "complete"
    parts/part-00000.parquet  the rows of chunk 0 (runs 0 .. chunk_size - 1), one file per finished chunk
    results.parquet           every row, only once the sweep is complete
    summary.png, summary.md   written by teleadapt.sweep.summary once the sweep is complete

Every file is written under a temporary name (``.NAME.partial``) and renamed into place with
``os.replace``, so a killed process leaves either a whole file or no file.  While a sweep is
incomplete there is no ``results.parquet``, so nothing in an unfinished folder looks complete.  A
``results.parquet`` damaged later (unreadable, or not the sweep's rows) is rebuilt from intact parts on
rerun; without them the rerun is refused (``--overwrite`` computes the sweep again).

A row is one (run, controller): ``run_id`` (int64), ``controller`` (string), one float64 column per
varied name (named as given to ``--vary``, in the document's units), then the float64 columns of
:data:`teleadapt.sweep.evaluate.METRICS`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .spec import SweepError

__all__ = ["MANIFEST", "PARTS", "RESULTS", "Store", "chunk_ranges", "identity_of"]

MANIFEST = "manifest.json"
RESULTS = "results.parquet"
PARTS = "parts"
_OWNED = (MANIFEST, RESULTS, "summary.png", "summary.md")  # what --overwrite may delete, with parts/
_FORMAT = 1


def identity_of(
    scenario_text: str,
    varies: list[tuple[str, str]],
    runs: int,
    seed: int,
    controllers: list[str],
    duration: float | None,
) -> dict:
    """What makes two sweeps the same: the scenario file's content, the specs, runs, seed, controllers
    and the ``--duration`` override [s]."""
    return {
        "format": _FORMAT,
        "scenario_sha256": hashlib.sha256(scenario_text.encode("utf-8")).hexdigest(),
        "vary": [list(v) for v in varies],
        "runs": runs,
        "seed": seed,
        "controllers": list(controllers),
        "duration": duration,
    }


def _digest(identity: dict) -> str:
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode("utf-8")).hexdigest()


def chunk_ranges(n_runs: int, chunk_size: int) -> list[range]:
    """Chunk ``k`` holds runs ``k * chunk_size`` up to the next chunk (the last one may be shorter)."""
    return [range(s, min(s + chunk_size, n_runs)) for s in range(0, n_runs, chunk_size)]


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Store:
    """The folder ``root`` of the sweep described by ``identity`` (see :func:`identity_of`).

    ``columns`` are the varied names; ``metrics`` the metric names; ``controllers`` in table order.
    """

    def __init__(
        self,
        root: str | Path,
        identity: dict,
        columns: tuple[str, ...],
        metrics: tuple[str, ...],
        controllers: tuple[str, ...],
    ):
        self.root = Path(root)
        self.identity = identity
        self.sweep_id = _digest(identity)
        self.columns = tuple(columns)
        self.metrics = tuple(metrics)
        self.controllers = tuple(controllers)
        self.schema = pa.schema(
            [("run_id", pa.int64()), ("controller", pa.string())]
            + [(c, pa.float64()) for c in self.columns + self.metrics]
        )

    # -- paths -----------------------------------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    @property
    def results_path(self) -> Path:
        return self.root / RESULTS

    def part_path(self, chunk: int) -> Path:
        return self.root / PARTS / f"part-{chunk:05d}.parquet"

    # -- state -----------------------------------------------------------------------------------
    def read_manifest(self) -> dict | None:
        try:
            return json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise SweepError(
                f"{self.manifest_path} is unreadable ({exc}); choose another --out or pass --overwrite"
            ) from None

    def check(self, overwrite: bool = False) -> str:
        """Without touching anything: ``"new"``, ``"resume"`` or ``"complete"``; a :class:`SweepError`
        if ``root`` holds something else (another sweep, or files that are not a sweep)."""
        if not self.root.exists():
            return "new"
        if not self.root.is_dir():
            raise SweepError(f"--out {self.root} exists and is not a folder")
        if overwrite:
            return "new"
        manifest = self.read_manifest()
        if manifest is None:
            if any(self.root.iterdir()):
                raise SweepError(
                    f"--out {self.root} holds files but no sweep ({MANIFEST}); choose another --out or pass --overwrite"
                )
            return "new"
        if manifest.get("sweep_id") != self.sweep_id:
            old = manifest.get("identity", {})
            differ = sorted(k for k in set(old) | set(self.identity) if old.get(k) != self.identity.get(k))
            differ_text = ", ".join(differ) or "identity"
            raise SweepError(
                f"--out {self.root} holds another sweep (it differs in {differ_text}); "
                "rerun with its arguments to resume it, choose another --out, or pass --overwrite "
                "to discard it"
            )
        if manifest.get("status") == "complete" and self.results_path.exists():
            return "complete"
        return "resume"

    def check_writable(self) -> None:
        """A :class:`SweepError` unless ``root`` can be made and written (e.g. not under ``/proc``, a file or a
        read-only file system); probes with a temporary folder, so that nothing is left behind."""
        import tempfile

        where = self.root
        while not where.exists() and where.parent != where:  # the nearest folder that exists
            where = where.parent
        if not where.is_dir():
            raise SweepError(f"--out {self.root}: {where} is not a folder; choose another --out")
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".teleadapt-probe-", dir=where))
        except OSError as exc:
            raise SweepError(
                f"--out {self.root}: cannot write in {where} ({exc.strerror or exc}); choose another --out"
            ) from None

    def results_problem(self, n_runs: int) -> str | None:
        """What is wrong with ``results.parquet`` for a sweep of ``n_runs`` runs (unreadable, other columns,
        other rows), or None when it holds exactly the expected rows."""
        try:
            table = pq.read_table(self.results_path)
        except (OSError, pa.ArrowException) as exc:
            text = (str(exc).splitlines() or [type(exc).__name__])[0]
            return f"unreadable: {text.split(chr(39) + ': ', 1)[-1]}"  # without "Could not open ... '<path>': "
        if table.schema.names != self.schema.names:
            return f"its columns are {table.schema.names}, not {self.schema.names}"
        have = Counter(zip(table.column("run_id").to_pylist(), table.column("controller").to_pylist(), strict=True))
        want = Counter((r, c) for r in range(n_runs) for c in self.controllers)
        if have != want:
            return (
                f"its {table.num_rows} rows are not the {n_runs * len(self.controllers)} (run, controller) rows "
                "of this sweep"
            )
        return None

    def chunk_size(self, requested: int) -> int:
        """The chunk size of the sweep in ``root`` if there is one (its parts are laid out by it)."""
        manifest = self.read_manifest()
        if manifest is not None and manifest.get("sweep_id") == self.sweep_id:
            return int(manifest["chunk_size"])
        return requested

    def create(self, info: dict, overwrite: bool = False) -> None:
        """Make ``root`` ready to take parts: on ``overwrite`` delete a previous sweep's files, remove
        temporary files and any stale ``results.parquet``, write the manifest with status "running"."""
        self.root.mkdir(parents=True, exist_ok=True)
        parts = self.root / PARTS
        if overwrite:
            for name in _OWNED:
                (self.root / name).unlink(missing_ok=True)
            if parts.is_dir():
                for p in parts.glob("part-*.parquet"):
                    p.unlink()
        parts.mkdir(exist_ok=True)
        for p in list(parts.glob(".*.partial")) + list(self.root.glob(".*.partial")):
            p.unlink(missing_ok=True)
        self.results_path.unlink(missing_ok=True)
        self._write_manifest({**info, "status": "running"})

    def _write_manifest(self, info: dict) -> None:
        body = {"sweep_id": self.sweep_id, "identity": self.identity, **info}
        _atomic_write(self.manifest_path, lambda fh: fh.write(json.dumps(body, indent=2).encode("utf-8")))

    def finished_chunks(self, chunks: list[range]) -> set[int]:
        """Chunks whose part holds exactly the expected (run_id, controller) rows."""
        done = set()
        for k, runs in enumerate(chunks):
            path = self.part_path(k)
            if not path.exists():
                continue
            try:
                table = pq.read_table(path, schema=self.schema)  # every column: finish() reads them all
            except (OSError, pa.ArrowException):
                continue  # unreadable: computed again and replaced
            want = Counter((r, c) for r in runs for c in self.controllers)
            have = Counter(zip(table.column("run_id").to_pylist(), table.column("controller").to_pylist(), strict=True))
            if have == want:
                done.add(k)
        return done

    # -- writing ---------------------------------------------------------------------------------
    def write_part(self, chunk: int, rows: list[dict]) -> Path:
        """Write the rows of one finished chunk atomically."""
        table = pa.Table.from_pylist(rows, schema=self.schema)
        path = self.part_path(chunk)
        _atomic_write(path, lambda fh: pq.write_table(table, fh))
        return path

    def finish(self, n_chunks: int, info: dict) -> Path:
        """Combine the parts into ``results.parquet`` (atomically) and mark the sweep complete."""
        table = pa.concat_tables([pq.read_table(self.part_path(k), schema=self.schema) for k in range(n_chunks)])
        _atomic_write(self.results_path, lambda fh: pq.write_table(table, fh))
        self._write_manifest({**info, "status": "complete"})
        return self.results_path

    def read_results(self) -> pa.Table:
        return pq.read_table(self.results_path)
