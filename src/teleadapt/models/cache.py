"""On-disk cache of compiled kernels, so that a second start does not re-derive a model.

An entry is one JSON file holding every generated kernel of one side model as a record of
:class:`~teleadapt.models.kernel.Kernel` (arguments, shape, assignments, stores: its Python and Numba
texts are printed from it) and the names that go with it (parameters, ``theta_d``, ``theta_k``).
Its file name is a SHA-256 of

* the robot description's ``key`` (its full content: geometry, inertias, uncertain values, nominal
  values; for a built-in robot, the source text of its datasheet module),
* the side configuration (operator/environment, gravity, active terms, force axes, parameterization),
* the source text of the derivation code itself (``teleadapt/models/*.py``),

so any change to any of them is a different entry, never a stale hit.  Entries are written atomically
(temporary file, then rename); an unreadable or corrupt entry is ignored and rebuilt.

Location: ``$TELEADAPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/teleadapt``, else ``~/.cache/teleadapt``.
``TELEADAPT_CACHE=off`` disables the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from functools import lru_cache
from pathlib import Path

__all__ = ["cache_dir", "enabled", "entry_key", "load", "store", "FORMAT"]

#: Layout of an entry, in its key and its ``format`` field: an entry of another one is never read.
#: 1: kernels as Python source texts (``"sources"``); 2: kernels as records (``"kernels"``).
FORMAT = 2


def enabled() -> bool:
    return os.environ.get("TELEADAPT_CACHE", "on").lower() not in ("off", "0", "no", "false")


def cache_dir() -> Path:
    if os.environ.get("TELEADAPT_CACHE_DIR"):
        return Path(os.environ["TELEADAPT_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "teleadapt"


@lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def entry_key(description_key: str, config: tuple) -> str:
    h = hashlib.sha256()
    for part in (f"format={FORMAT}", description_key, repr(config), _code_fingerprint()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _path(key: str) -> Path:
    return cache_dir() / f"{key}.json"


def load(key: str) -> dict | None:
    """The entry for ``key``, or None (absent, disabled, unreadable or of another format)."""
    if not enabled():
        return None
    try:
        data = json.loads(_path(key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("key") != key:
        return None
    return data


def store(key: str, entry: dict) -> Path | None:
    """Write ``entry`` atomically; a cache that cannot be written only costs a warning."""
    if not enabled():
        return None
    path = _path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump({"format": FORMAT, "key": key, **entry}, fh)
        os.replace(tmp, path)
    except OSError as exc:
        warnings.warn(
            f"teleadapt: cannot write the kernel cache at {path.parent} ({exc}); "
            "models will be derived again next time",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    return path
