"""Writing result directories and files so that a reader sees the old or the new, never a mix.

* A result directory is written into a temporary sibling ``.tmp-<name>~XXXX`` and swapped into
  place in one step: ``renameat2(RENAME_EXCHANGE)`` (Linux >= 3.15, through ``ctypes``), then
  the old copy, now under the temporary name, is removed.  Where the call is missing or the file
  system refuses it, two renames with the old copy parked at ``.old-<name>~<pid>``; a crash
  between them is repaired by :func:`clean_stale` on the next run (the parked copy is restored).
* :func:`jsonable`: a result as JSON-ready Python values.
* One process at a time writes a name: :func:`name_lock` holds ``flock`` on ``.<name>.lock``.
* New directories and files get the permissions of the user's umask (``mkdtemp`` alone makes
  them 0700).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_held: dict[str, int] = {}  # lock path -> depth (a process re-entering its own lock)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def dir_mode() -> int:
    """Permissions of a new directory under the current umask."""
    return 0o777 & ~_umask()


def file_mode() -> int:
    """Permissions of a new file under the current umask."""
    return 0o666 & ~_umask()


def _renameat2() -> Callable[..., int] | None:
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _renameat2()


def exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically; False if this system cannot (then nothing moved)."""
    if _RENAMEAT2 is None:
        return False
    rc = _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def make_temp_dir(out: Path, name: str) -> Path:
    """A new empty ``out/.tmp-<name>~XXXX`` with the umask's permissions."""
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{name}~", dir=out))
    os.chmod(tmp, dir_mode())
    return tmp


def replace_dir(tmp: Path, final: Path) -> None:
    """Move the complete directory ``tmp`` to ``final``, replacing it in one step."""
    if not final.exists():
        os.rename(tmp, final)
        return
    if exchange(tmp, final):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old result
        return
    old = final.with_name(f".old-{final.name}~{os.getpid()}")
    os.rename(final, old)
    try:
        os.rename(tmp, final)
    except BaseException:
        os.rename(old, final)
        raise
    shutil.rmtree(old, ignore_errors=True)


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically (a temporary file in the same directory, then a rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".tmp-{path.name}~", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def prepare_out(out: Path, field: str = "--out") -> Path:
    """Create the output root (or refuse it, :class:`InputError`) before any long work."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(field, f"{out} exists and is not a directory") from None
    except OSError as exc:
        raise InputError(field, f"cannot create {out} ({exc.strerror})") from None
    if not out.is_dir():
        raise InputError(field, f"{out} is not a directory")
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(field, f"{out} is not writable")
    return out


def check_out(out: Path, field: str = "--out") -> Path:
    """Refuse an output root that could not be created or written (:class:`InputError`),
    without creating anything: checked before a long solve, created when the result is saved."""
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(field, f"{probe} exists and is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(field, f"{probe} is not writable")
    return out


def inside(out: Path, name: str, field: str = "name") -> Path:
    """``out/name``, checked to be a direct child of ``out`` (never its parent or elsewhere)."""
    final = out / name
    if final.resolve().parent != out.resolve() or name in ("", ".", ".."):
        raise InputError(field, f"{name!r} would be written outside {out}")
    return final


@contextmanager
def name_lock(out: Path, name: str) -> Iterator[None]:
    """Hold the lock of result ``name`` under ``out`` (re-entrant within a process).

    Raises :class:`InputError` at once if another process holds it.
    """
    path = out / f".{name}.lock"
    key = str(path.resolve())
    if key in _held:
        _held[key] += 1
        try:
            yield
        finally:
            _held[key] -= 1
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, file_mode())
    except OSError as exc:
        raise InputError(str(path), f"cannot create the lock file ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                str(out / name), "another kamambare-ocp process is writing this result"
            ) from None
        _held[key] = 1
        try:
            yield
        finally:
            del _held[key]
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def clean_stale(out: Path, name: str, say: Callable[[str], None]) -> None:
    """Remove what an interrupted or crashed writer of ``name`` left (call under its lock).

    ``.tmp-<name>~*`` are removed.  A parked ``.old-<name>~*`` is put back if ``<name>`` itself
    is missing (a crash between the two renames of the fallback), removed otherwise.
    """
    final = out / name
    for p in sorted(out.glob(f".tmp-{name}~*")):
        shutil.rmtree(p, ignore_errors=True)
        say(f"removed {p}, left by an interrupted run")
    for p in sorted(out.glob(f".old-{name}~*"), key=lambda q: q.stat().st_mtime, reverse=True):
        if not final.exists():
            os.rename(p, final)
            say(f"restored {final} from {p.name}, left by an interrupted replacement")
        else:
            shutil.rmtree(p, ignore_errors=True)
            say(f"removed {p}, left by an interrupted replacement")


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy arrays and scalars as lists and Python numbers (non-finite floats as
    strings), ready for :func:`json.dumps`."""
    return _jsonable(obj)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


__all__ = [
    "check_out",
    "clean_stale",
    "dir_mode",
    "exchange",
    "file_mode",
    "inside",
    "jsonable",
    "make_temp_dir",
    "name_lock",
    "prepare_out",
    "replace_dir",
    "write_text",
]
