"""Writing a run directory all-or-nothing, one writer at a time.

A run directory is built in a temporary sibling ``.<name>.tmp-<pid>-<random>`` and swapped in
for the old one only when everything is written: the old directory is renamed away, the new
one renamed in, then the old one deleted. An exception (Ctrl-C included) anywhere before that
removes the temporary directory and leaves the old one as it was.

While a writer works, it holds an exclusive :func:`fcntl.flock` on ``.<name>.lock`` next to
the directory; a second writer into the same directory fails at once with
:class:`RunDirectoryBusyError` (pid of the first). The lock dies with its process, and the
next writer removes what a dead one left behind (its temporary directory; a swap cut in half
is undone).

Only an absent path, an empty directory or an avtflock run directory (one holding
``metrics.json`` or ``timeseries.npz``) is replaced; anything else is refused with
:class:`OutputDirectoryError` — a user's unrelated directory is never deleted.

Usage::

    with run_directory("results/my-run") as tmp:   # locked, checked, empty staging directory
        (tmp / "metrics.json").write_text("{}")
    # results/my-run now holds exactly what was written into tmp
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from avtflock._signals import signals_deferred
from avtflock.errors import InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locking
    fcntl = None  # type: ignore[assignment]

#: Files whose presence marks a directory as an avtflock run directory (safe to replace).
RUN_MARKERS = ("metrics.json", "timeseries.npz")
#: The most numbered alternatives tried for a default directory (``paper-2`` … ``paper-N``).
MAX_NUMBER = 10_000


class OutputDirectoryError(InputError):
    """A run directory that cannot be written or must not be replaced (one-line message)."""


class RunDirectoryBusyError(OutputDirectoryError):
    """Another process is writing the same run directory."""


def is_run_directory(path: Path) -> bool:
    """Whether ``path`` is a directory holding ``metrics.json`` or ``timeseries.npz``."""
    return path.is_dir() and any((path / m).exists() for m in RUN_MARKERS)


def holds_run(path: Path, scenario_toml: str, seed: int) -> bool:
    """Whether ``path`` is a run directory of exactly this scenario text and seed."""
    try:
        if (path / "scenario.toml").read_text(encoding="utf-8") != scenario_toml:
            return False
        metrics = json.loads((path / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):  # missing, unreadable, not UTF-8, not JSON
        return False
    return isinstance(metrics, dict) and metrics.get("seed") == seed


def _is_empty_dir(path: Path) -> bool:
    try:
        return path.is_dir() and not any(path.iterdir())
    except OSError:
        return False


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_directory_path(target: str | Path) -> Path:
    """Check that ``target`` can be a directory, without touching anything: not an empty
    path, not a regular file, not under a regular file. Returns its real path (symbolic links
    followed). For directories that are added to rather than replaced (sweeps)."""
    text = str(target)
    if not text.strip():
        raise OutputDirectoryError(f"{text!r}: empty path; give a directory such as results/my-run")
    real = Path(os.path.realpath(text))
    if real.exists() and not real.is_dir():
        raise OutputDirectoryError(f"{text}: is a file, not a directory")
    for parent in real.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputDirectoryError(f"{text}: {parent} is a file, not a directory")
            break
    return real


def check_target(target: str | Path) -> Path:
    """Check the shape of a run-directory path without touching anything; returns the real
    path (symbolic links followed) that will be replaced.

    Refused: an empty path, ``.``/``..``/``/`` (no directory name of its own), the current
    directory or one of its ancestors, a regular file, a path under a regular file.
    """
    shown = str(target)
    real = check_directory_path(target)
    if Path(shown).name in ("", ".", "..") or real.name in ("", ".", ".."):
        raise OutputDirectoryError(
            f"{shown}: not a directory name of its own; give a directory such as results/my-run"
        )
    cwd = Path(os.path.realpath(Path.cwd()))
    if real == cwd or real in cwd.parents:
        raise OutputDirectoryError(
            f"{shown}: is the current directory or contains it; choose another directory"
        )
    return real


class RunDirectoryWriter:
    """Context manager that stages a run directory and swaps it in (module docstring).

    Parameters
    ----------
    target : str or Path
        The run directory to (re)place.
    numbered : (scenario_toml, seed), optional
        ``target`` is a default path: if it holds anything but this very run (same
        ``scenario.toml`` text and seed) or another process is writing it, use ``target-2``,
        ``target-3``, … instead — the first that is absent, empty, or holds this run. Without
        it, ``target`` itself is used and refused if busy or not replaceable.

    After ``__enter__``: :attr:`target` is the directory that will be replaced, :attr:`path`
    the (empty) staging directory to write into.
    """

    def __init__(self, target: str | Path, *, numbered: tuple[str, int] | None = None) -> None:
        self.requested = target
        self.numbered = numbered
        self.target: Path = Path(target)
        self.path: Path = Path()
        self._real = Path()
        self._lock_fd: int | None = None
        self._lock_path = Path()

    # ------------------------------------------------------------------ entering

    def __enter__(self) -> RunDirectoryWriter:
        shown = Path(str(self.requested))
        try:
            real = check_target(self.requested)
        except OutputDirectoryError:
            # A default path taken by a file is only skipped, like any other taken one.
            real = Path(os.path.realpath(shown))
            if self.numbered is None or not real.is_file():
                raise
            check_target(real.parent / f"{real.name}-2")
        try:
            real.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputDirectoryError(
                f"{shown}: cannot create {real.parent}: {_why(exc)}"
            ) from None
        if self.numbered is None:
            self._lock(real, shown)
            try:
                self._recover(real)
                if not (not real.exists() or _is_empty_dir(real) or is_run_directory(real)):
                    raise OutputDirectoryError(
                        f"{shown}: exists and is not an avtflock run directory (no "
                        f"{' or '.join(RUN_MARKERS)}); not replacing it, choose another directory"
                    )
            except BaseException:
                self._unlock()
                raise
            self.target, self._real = shown, real
        else:
            self._claim_numbered(shown, real, *self.numbered)
        try:
            self.path = self._stage()
        except BaseException:
            self._unlock()
            raise
        return self

    def _claim_numbered(self, shown: Path, real: Path, scenario_toml: str, seed: int) -> None:
        for k in range(1, MAX_NUMBER + 1):
            suffix = "" if k == 1 else f"-{k}"
            cand_real = real.with_name(real.name + suffix)
            cand_shown = shown.with_name(shown.name + suffix)
            if cand_real.exists() and not cand_real.is_dir():
                continue
            try:
                self._lock(cand_real, cand_shown)
            except RunDirectoryBusyError:
                continue
            try:
                self._recover(cand_real)
                if (
                    not cand_real.exists()
                    or _is_empty_dir(cand_real)
                    or holds_run(cand_real, scenario_toml, seed)
                ):
                    self.target, self._real = cand_shown, cand_real
                    return
            except BaseException:
                self._unlock()
                raise
            self._unlock()
        raise OutputDirectoryError(
            f"{shown}: {shown}-2 … {shown}-{MAX_NUMBER} are all taken; give --out"
        )

    def _lock(self, real: Path, shown: Path) -> None:
        """Take the exclusive lock of ``real`` (``.<name>.lock`` next to it)."""
        lock_path = real.parent / f".{real.name}.lock"
        if fcntl is None:  # pragma: no cover
            self._lock_path, self._lock_fd = lock_path, None
            return
        while True:
            try:
                fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputDirectoryError(
                    f"{shown}: cannot write in {real.parent}: {_why(exc)}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = ""
                with contextlib.suppress(OSError, ValueError, IndexError):
                    holder = f" (pid {int(os.pread(fd, 32, 0).split()[0])})"
                os.close(fd)
                raise RunDirectoryBusyError(
                    f"{shown}: another avtflock run is writing here{holder}; wait for it or "
                    "choose another --out"
                ) from None
            except OSError as exc:
                os.close(fd)
                raise OutputDirectoryError(
                    f"{shown}: cannot lock {lock_path}: {_why(exc)}"
                ) from None
            # The previous holder removes the lock file before releasing it: if the file we
            # locked is no longer the one at lock_path, try again with the current one.
            try:
                same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_path, self._lock_fd = lock_path, fd

    def _unlock(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            self._lock_path.unlink()  # while still holding it (see _lock)
        os.close(self._lock_fd)
        self._lock_fd = None

    def _leftovers(self, real: Path, kind: str) -> list[Path]:
        try:
            return sorted(real.parent.glob(f".{real.name}.{kind}-*"))
        except OSError:
            return []

    def _recover(self, real: Path) -> None:
        """Under the lock: undo a swap cut in half, delete what dead writers left behind."""
        olds = self._leftovers(real, "old")
        with signals_deferred():
            if olds and not real.exists():  # killed between the two renames: put it back
                newest = max(olds, key=lambda p: p.stat().st_mtime)
                with contextlib.suppress(OSError):
                    os.rename(newest, real)
            for stale in olds + self._leftovers(real, "tmp"):
                if stale.exists() and stale.is_dir() and not stale.is_symlink():
                    shutil.rmtree(stale, ignore_errors=True)

    def _stage(self) -> Path:
        real = self._real
        token = secrets.token_hex(4)
        tmp = real.parent / f".{real.name}.tmp-{os.getpid()}-{token}"
        try:
            tmp.mkdir(mode=0o755)
        except OSError as exc:
            raise OutputDirectoryError(
                f"{self.target}: cannot write in {real.parent}: {_why(exc)}"
            ) from None
        return tmp

    # ------------------------------------------------------------------ leaving

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc_type is None:
                self.commit()
            else:
                self.discard()
        finally:
            self._unlock()

    def discard(self) -> None:
        """Remove the staging directory; the target stays as it was."""
        with signals_deferred():
            shutil.rmtree(self.path, ignore_errors=True)

    def commit(self) -> None:
        """Swap the staging directory in for the target (old one renamed away, then deleted)."""
        real, tmp = self._real, self.path
        with signals_deferred():
            try:
                if real.exists() or real.is_symlink():
                    old = real.parent / f".{real.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
                    os.rename(real, old)
                    try:
                        os.rename(tmp, real)
                    except OSError:
                        os.rename(old, real)
                        raise
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.rename(tmp, real)
            except OSError as exc:
                shutil.rmtree(tmp, ignore_errors=True)
                raise OutputDirectoryError(
                    f"{self.target}: cannot replace it: {_why(exc)}"
                ) from None


@contextlib.contextmanager
def run_directory(target: str | Path) -> Iterator[Path]:
    """Stage ``target``: yields an empty directory to write into; on leaving without an
    error it replaces ``target`` as a whole, on an error (Ctrl-C included) it is removed and
    ``target`` stays as it was. Raises :class:`OutputDirectoryError` (before anything is
    written) if ``target`` is not replaceable, :class:`RunDirectoryBusyError` if another
    process is writing it."""
    with RunDirectoryWriter(target) as writer:
        yield writer.path


@contextlib.contextmanager
def run_directory_lock(target: str | Path) -> Iterator[Path]:
    """Hold the lock of the run directory ``target`` without staging anything (yields its
    real path): for a writer that adds a file to an existing run directory, so that it never
    races a run that replaces the directory. Raises :class:`RunDirectoryBusyError` if another
    process holds it."""
    writer = RunDirectoryWriter(target)
    real = check_target(target)
    writer._lock(real, Path(str(target)))
    try:
        yield real
    finally:
        writer._unlock()


@contextmanager
def atomic_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; renamed onto ``path`` when the block
    ends without an error (readable by all: 0644), removed otherwise — so a crash never leaves
    a half-written file. ``suffix``: for writers that go by the file extension."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; output files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_file(path: Path, mode: str = "wb", **open_args: Any) -> Iterator[IO[Any]]:
    """An open file whose content replaces ``path`` only once it is complete (atomic_path)."""
    with atomic_path(path) as tmp, open(tmp, mode, **open_args) as fh:
        yield fh


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_file`."""
    with atomic_file(path) as fh:
        fh.write(data)
