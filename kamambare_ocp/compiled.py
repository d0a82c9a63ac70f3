"""Compiled per-point functions, cached on disk.

:func:`compile_functions` generates C for a set of CasADi functions (``casadi.CodeGenerator``),
compiles it into a shared library with the C compiler and loads the functions back with
``casadi.external``.  The library is cached in a user directory under a key that hashes the
generated code, the compiler (its path and ``--version``), the flags and the CasADi version, so a
cached library is never stale: different code is a different file.  An index (``index/`` in
the cache) maps a digest of the functions' serialisation to the library, so a warm build finds
it without generating the code (:func:`function_digest`).  Concurrent writers are safe:
each compiles into its own temporary file in the cache directory and renames it into place
(atomic on one file system); a reader only ever sees a complete library.

When there is no compiler or the compilation fails, the original (interpreted) functions are
returned and one warning line goes to the ``kamambare_ocp.compiled`` logger.

Settings (environment)
    ``KAMAMBARE_OCP_COMPILE``: ``0`` (or ``false``/``no``/``off``) disables compilation.
    ``KAMAMBARE_OCP_CACHE``: the cache directory (default ``$XDG_CACHE_HOME/kamambare_ocp``,
    else ``~/.cache/kamambare_ocp``).
    ``KAMAMBARE_OCP_CFLAGS``: compiler flags for every function (default: by size, see
    :data:`FAST_FLAGS`).
    ``CC``: the C compiler (default ``gcc``, else ``cc``).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca

LOG = logging.getLogger(__name__)

#: Optimisation flags by function size (benchmarks/bench_compiled.py, docs/performance.md):
#: ``-O1`` evaluates 8-15x faster than CasADi's virtual machine, ``-O0`` 4-7x, but gcc's register
#: allocation makes ``-O1`` superlinear in the function size (pushing stage: its 31k-instruction
#: Jacobian 8.6 s, its 92k-instruction Hessian ~50-130 s, once: cached; ``-O0`` 2-3 s; with one NLP
#: per pushing solve the Hessian's -O1 pays back, docs/performance.md).  Functions of at most
#: :data:`O1_MAX_INSTRUCTIONS` SX instructions get :data:`FAST_FLAGS`, larger ones
#: :data:`LARGE_FLAGS`.  ``-ffp-contract=off``: no fused multiply-adds, so the compiled results
#: equal the interpreted ones bit for bit on every architecture.
FAST_FLAGS: tuple[str, ...] = ("-O1", "-ffp-contract=off")
LARGE_FLAGS: tuple[str, ...] = ("-O0", "-ffp-contract=off")
O1_MAX_INSTRUCTIONS = 100_000

#: Environment variables: the switch, the cache directory, flags for every function.
ENV_SWITCH = "KAMAMBARE_OCP_COMPILE"
ENV_CACHE = "KAMAMBARE_OCP_CACHE"
ENV_FLAGS = "KAMAMBARE_OCP_CFLAGS"
#: subdirectory of the cache: ``<function_digest>`` -> the library's file name
INDEX_DIR = "index"


@dataclass
class CompileStats:
    """Counters of this process: libraries compiled, loaded from the cache, and failures."""

    compiled: int = 0
    cache_hits: int = 0
    failures: int = 0
    compile_time_s: float = 0.0


#: What this process has done so far (tests read it).
STATS = CompileStats()


def compile_enabled(setting: bool | None = None) -> bool:
    """Whether to compile: never when the environment switch is off (``0``, ``false``, ``no``,
    ``off``), else ``setting`` (None: yes)."""
    value = os.environ.get(ENV_SWITCH, "1").strip().lower()
    if value in ("0", "false", "no", "off"):
        return False
    return setting is not False


def cache_dir() -> Path:
    """The cache directory (not created)."""
    env = os.environ.get(ENV_CACHE)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "kamambare_ocp"


def _compiler() -> str | None:
    """The C compiler: ``$CC`` if set (even if it does not exist), else gcc or cc on PATH."""
    cc = os.environ.get("CC")
    if cc:
        return cc
    return shutil.which("gcc") or shutil.which("cc")


@lru_cache(maxsize=8)
def _compiler_identity(cc: str) -> str | None:
    """``cc --version`` (first line) with the resolved path, or None if it does not run."""
    try:
        out = subprocess.run(
            [cc, "--version"], capture_output=True, text=True, timeout=30, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    path = shutil.which(cc) or cc
    return f"{path}\n{out.stdout.splitlines()[0] if out.stdout else ''}"


def generate_code(functions: Sequence[ca.Function], name: str) -> str:
    """The C source of ``functions`` in one file (``casadi.CodeGenerator``)."""
    gen = ca.CodeGenerator(name + ".c", {"with_header": False, "verbose": False})
    for f in functions:
        gen.add(f)
    return gen.dump()


def library_key(code: str, cc_identity: str, flags: Sequence[str]) -> str:
    """The cache key: SHA-256 of the code, the compiler, the flags and the CasADi version."""
    h = hashlib.sha256()
    for part in (code, cc_identity, " ".join(flags), ca.__version__):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def function_digest(
    functions: Sequence[ca.Function], name: str, cc_identity: str, flags: Sequence[str]
) -> str | None:
    """SHA-256 of the functions' serialisation (complete: it rebuilds them, so equal digests
    mean equal generated code), the library name, the compiler, the flags and the CasADi
    version: the key of the index that finds a cached library without generating its code
    (about 3x cheaper); None if a function does not serialise."""
    h = hashlib.sha256()
    try:
        parts = [name, cc_identity, " ".join(flags), ca.__version__]
        parts += [f.serialize() for f in functions]
    except RuntimeError:
        return None
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def _indexed_library(digest: str | None) -> Path | None:
    """The cached library the index records for ``digest``, if it is there."""
    if digest is None:
        return None
    try:
        lib = (cache_dir() / INDEX_DIR / digest).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    target = cache_dir() / lib
    ok = lib.endswith(".so") and "/" not in lib and target.is_file()
    return target if ok else None


def _record_index(digest: str | None, target: Path) -> None:
    """Record ``digest -> target`` in the index (atomic; a failure only costs a code
    generation next time)."""
    if digest is None:
        return
    d = cache_dir() / INDEX_DIR
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=d)
        with os.fdopen(fd, "w") as fh:
            fh.write(target.name)
        os.replace(tmp, d / digest)
    except OSError:
        return


def choose_flags(f: ca.Function) -> tuple[str, ...]:
    """Compiler flags for ``f``: ``$KAMAMBARE_OCP_CFLAGS`` if set, else by its size."""
    env = os.environ.get(ENV_FLAGS)
    if env is not None:
        return tuple(env.split())
    n = f.n_instructions() if f.is_a("SXFunction") else 0
    return FAST_FLAGS if n <= O1_MAX_INSTRUCTIONS else LARGE_FLAGS


@dataclass
class _Job:
    """One library: its functions (indices), target file, and the compiler run if needed."""

    indices: list[int]
    target: Path
    proc: subprocess.Popen | None = None
    src: str = ""
    so: str = ""
    digest: str | None = None
    indexed: bool = False


def _start_build(code: str, target: Path, cc: str, flags: Sequence[str]) -> _Job:
    """Start compiling ``code`` into a temporary library next to ``target``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, src = tempfile.mkstemp(suffix=".c", prefix=".tmp-", dir=target.parent)
    so = src[:-2] + ".so"
    with os.fdopen(fd, "w") as fh:
        fh.write(code)
    cmd = [cc, *flags, "-fPIC", "-shared", src, "-o", so, "-lm"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return _Job([], target, proc, src, so)


def _finish_build(job: _Job) -> None:
    """Wait for the compiler; rename the library into place (atomic) or raise RuntimeError."""
    assert job.proc is not None
    try:
        _, err = job.proc.communicate()
        if job.proc.returncode != 0:
            last = (err.strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeError(f"the compiler exited with {job.proc.returncode}: {last}")
        os.replace(job.so, job.target)
    finally:
        for p in (job.src, job.so):
            if os.path.exists(p):
                os.unlink(p)


def compile_functions(
    functions: Sequence[ca.Function],
    name: str = "kocp",
    *,
    flags: Sequence[str] | None = None,
) -> list[ca.Function]:
    """The functions compiled (from the cache when there), or the originals on failure.

    Parameters
    ----------
    functions
        CasADi functions with distinct names (SX functions: their code is self-contained).
    name
        Prefix of the library file names.
    flags
        Compiler flags for every function (part of the cache key); None: :func:`choose_flags`.
        Functions that share flags share one library; the libraries compile concurrently.

    Returns
    -------
    list of casadi.Function
        ``casadi.external`` functions of the same names and signatures, or the original
        function wherever no compiler exists or compiling or loading failed (one warning).
    """
    out = list(functions)
    cc = _compiler()
    ident = _compiler_identity(cc) if cc else None
    if ident is None:
        STATS.failures += 1
        LOG.warning("no working C compiler (%s): using uncompiled functions", cc or "none found")
        return out
    groups: dict[tuple[str, ...], list[int]] = {}
    for i, f in enumerate(out):
        groups.setdefault(tuple(flags) if flags is not None else choose_flags(f), []).append(i)
    t0 = time.perf_counter()
    jobs = []
    try:
        for fl, idx in groups.items():
            digest = function_digest([out[i] for i in idx], name, ident, fl)
            target = _indexed_library(digest)
            if target is not None:
                job = _Job(idx, target, indexed=True)
            else:
                code = generate_code([out[i] for i in idx], name)
                target = cache_dir() / f"{name}-{library_key(code, ident, fl)}.so"
                job = _Job(idx, target) if target.exists() else _start_build(code, target, cc, fl)
            job.indices, job.digest = idx, digest
            jobs.append(job)
    except OSError as exc:
        STATS.failures += 1
        LOG.warning("compiling %s failed (%s): using uncompiled functions", name, exc)
        return list(functions)
    building = False
    for job in jobs:
        try:
            if job.proc is None:
                STATS.cache_hits += 1
            else:
                building = True
                _finish_build(job)
                STATS.compiled += 1
            loaded = [ca.external(out[i].name(), str(job.target)) for i in job.indices]
            if not job.indexed:
                _record_index(job.digest, job.target)
        except (OSError, RuntimeError) as exc:
            STATS.failures += 1
            LOG.warning("compiling %s failed (%s): using uncompiled functions", name, exc)
            if job.proc is None:  # an unloadable cached library: rebuilt next time
                job.target.unlink(missing_ok=True)
            continue
        for i, g in zip(job.indices, loaded, strict=True):
            out[i] = g
    if building:
        STATS.compile_time_s += time.perf_counter() - t0
    return out


__all__ = [
    "ENV_CACHE",
    "ENV_FLAGS",
    "ENV_SWITCH",
    "INDEX_DIR",
    "FAST_FLAGS",
    "LARGE_FLAGS",
    "O1_MAX_INSTRUCTIONS",
    "STATS",
    "CompileStats",
    "cache_dir",
    "choose_flags",
    "compile_enabled",
    "compile_functions",
    "function_digest",
    "generate_code",
    "library_key",
]
