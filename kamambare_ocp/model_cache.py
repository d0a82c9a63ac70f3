"""Built models cached on disk across processes.

A stage's build derives CasADi functions (its DAE, boundary conditions and rows, the compiled
per-point functions of the NLP) and numbers (the guess, the screening's selection, static maps)
from its problem file alone.  :func:`store` keeps such a *payload* under a key, :func:`load`
gives it back in a later process, so a warm build skips the symbolic work.

Key (:func:`key`)
    SHA-256 of the entry's kind, the caller's parts (e.g. the problem and the resolved robot as
    JSON), the package's source (every ``kamambare_ocp/**/*.py`` and the files under
    ``kamambare_ocp/data``, :func:`source_digest`), the versions of CasADi, NumPy and Python,
    the C compiler (its resolved path, size and modification time) and the compile flags of the
    environment.  A change to any of them is another file: an entry is never stale.
Format
    One pickle per entry.  Its CasADi objects (``SX``, ``MX``, ``DM``, ``Function``,
    ``Sparsity``) go through one ``casadi.StringSerializer``, so symbols that several
    expressions share stay shared, and a compiled function is stored as its library's path.
Writes
    Into a temporary file in the cache directory, then renamed into place (atomic on one file
    system): a reader sees a whole entry or none.  Concurrent writers of one key write equal
    entries; the last rename wins.
Reads
    A missing, truncated or unreadable entry (also one whose compiled library was deleted from
    the cache) is a miss: the caller builds and stores it again.  Entries are trusted like the
    compiled libraries next to them (the user's own cache directory).
Settings
    On with the compile cache (``KAMAMBARE_OCP_COMPILE``: ``0`` turns both off), in
    ``<cache>/models`` (:func:`kamambare_ocp.compiled.cache_dir`).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import pickle
import platform
import shutil
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .atomic import file_mode
from .compiled import ENV_FLAGS, cache_dir, compile_enabled

LOG = logging.getLogger(__name__)

#: the entries' layout (part of the key)
FORMAT = 1
#: subdirectory of the cache
MODELS_DIR = "models"
_CASADI = (ca.SX, ca.MX, ca.DM, ca.Function, ca.Sparsity)
_PACKAGE = Path(__file__).resolve().parent


@dataclass
class ModelCacheStats:
    """Counters of this process: entries found, missed, written, and unreadable ones."""

    hits: int = 0
    misses: int = 0
    stores: int = 0
    failures: int = 0


#: What this process has done so far (tests read it).
STATS = ModelCacheStats()


def enabled() -> bool:
    """Whether the model cache is on: with the compile cache's switch."""
    return compile_enabled(None)


@lru_cache(maxsize=1)
def source_digest() -> str:
    """SHA-256 of the package's source files and data files (relative paths and bytes)."""
    files = sorted(_PACKAGE.rglob("*.py")) + sorted(
        p for p in (_PACKAGE / "data").rglob("*") if p.is_file()
    )
    h = hashlib.sha256()
    for p in files:
        h.update(str(p.relative_to(_PACKAGE)).encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _compiler_stamp() -> str:
    """The C compiler as the compile cache finds it: resolved path, size, modification time
    (a changed compiler is another key; cheaper than running it)."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc") or ""
    path = shutil.which(cc) or cc
    try:
        real = os.path.realpath(path)
        st = os.stat(real)
        return f"{cc}|{real}|{st.st_size}|{st.st_mtime_ns}"
    except OSError:
        return f"{cc}|missing"


def key(kind: str, *parts: Any) -> str:
    """The key of an entry of ``kind`` built from ``parts`` (JSON-able values; anything else
    by ``repr``) in this package, with these libraries and this compiler."""
    h = hashlib.sha256()
    env = [
        FORMAT,
        kind,
        source_digest(),
        ca.__version__,
        np.__version__,
        sys.version,
        platform.machine(),
        _compiler_stamp(),
        os.environ.get(ENV_FLAGS, ""),
    ]
    for part in (*env, *parts):
        h.update(json.dumps(part, sort_keys=True, default=repr).encode())
        h.update(b"\0")
    return h.hexdigest()[:40]


def problem_key(kind: str, problem: Any, robot: Any, *extra: Any) -> str | None:
    """The key of ``kind`` for a problem (its name and description left out) and its resolved
    robot (both pydantic models), or None when the cache is off."""
    if not enabled():
        return None
    p = problem.model_dump(mode="json", exclude={"name", "description"})
    return key(kind, p, robot.model_dump(mode="json"), *extra)


def _path(kind: str, digest: str) -> Path:
    return cache_dir() / MODELS_DIR / f"{kind}-{digest}.pkl"


class _Pickler(pickle.Pickler):
    """A pickler that packs every CasADi object into one serializer (ids: their order)."""

    def __init__(self, fh: io.BytesIO, ser: ca.StringSerializer) -> None:
        super().__init__(fh, protocol=pickle.HIGHEST_PROTOCOL)
        self._ser = ser
        self._ids: dict[int, int] = {}
        self._keep: list[Any] = []

    def persistent_id(self, obj: Any) -> int | None:
        if not isinstance(obj, _CASADI):
            return None
        if id(obj) not in self._ids:
            self._ser.pack(obj)
            self._ids[id(obj)] = len(self._ids)
            self._keep.append(obj)  # (ids stay unique while pickling)
        return self._ids[id(obj)]


class _Unpickler(pickle.Unpickler):
    def __init__(self, fh: io.BytesIO, objects: list[Any]) -> None:
        super().__init__(fh)
        self._objects = objects

    def persistent_load(self, pid: Any) -> Any:
        return self._objects[pid]


def dumps(payload: Any) -> bytes:
    """``payload`` as bytes (pickle, its CasADi objects serialized together)."""
    ser = ca.StringSerializer()
    fh = io.BytesIO()
    p = _Pickler(fh, ser)
    p.dump(payload)
    outer = {"format": FORMAT, "count": len(p._ids), "casadi": ser.encode()}
    outer["pickle"] = fh.getvalue()
    return pickle.dumps(outer, protocol=pickle.HIGHEST_PROTOCOL)


def loads(data: bytes) -> Any:
    """The payload of :func:`dumps` (raises on damaged data)."""
    outer = pickle.loads(data)  # noqa: S301 - the user's own cache (module docstring)
    if not isinstance(outer, dict) or outer.get("format") != FORMAT:
        raise ValueError("not a model cache entry of this format")
    objects: list[Any] = []
    if outer["count"]:
        de = ca.StringDeserializer(outer["casadi"])
        objects = [de.unpack() for _ in range(outer["count"])]
    return _Unpickler(io.BytesIO(outer["pickle"]), objects).load()


def load(kind: str, digest: str) -> Any | None:
    """The payload stored under ``kind`` and ``digest``, or None (off, missing, unreadable)."""
    if not enabled():
        return None
    try:
        data = _path(kind, digest).read_bytes()
    except OSError:
        STATS.misses += 1
        return None
    try:
        out = loads(data)
    except Exception as exc:  # noqa: BLE001 - any damage is a miss (rebuilt, rewritten)
        STATS.failures += 1
        LOG.info("model cache entry %s-%s unreadable (%s): building", kind, digest, exc)
        return None
    STATS.hits += 1
    return out


def store(kind: str, digest: str, payload: Any) -> bool:
    """Keep ``payload`` under ``kind`` and ``digest`` (atomic); False when off or when it
    cannot be written or serialized (the next build builds again)."""
    if not enabled():
        return False
    path = _path(kind, digest)
    try:
        data = dumps(payload)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, file_mode())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except (OSError, RuntimeError, TypeError, pickle.PicklingError) as exc:
        LOG.info("model cache entry %s-%s not written (%s)", kind, digest, exc)
        return False
    STATS.stores += 1
    return True


__all__ = [
    "FORMAT",
    "MODELS_DIR",
    "STATS",
    "ModelCacheStats",
    "dumps",
    "enabled",
    "key",
    "load",
    "loads",
    "problem_key",
    "source_digest",
    "store",
]
