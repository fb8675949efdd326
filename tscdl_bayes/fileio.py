"""Writing outputs all-or-nothing: a failed, interrupted or killed command leaves the old output or the new one.

- :func:`atomic_file` / :func:`atomic_path`: one file, written under a temporary name beside it and moved into place
  with ``os.replace`` (atomic on one filesystem).
- :class:`OutputFolder`: a whole output folder. Its checks run when it is created, before any work (OUT must be a
  folder or nothing; not the data or fit folder, nor hold them; empty unless ``force``). The run is written into a
  temporary folder beside OUT (``.OUT.tmp-<pid>-*``) and swapped in at the end: with Linux's
  ``renameat2(RENAME_EXCHANGE)`` in one atomic step, elsewhere by renaming the old folder away, the new one in, and
  deleting the old. Without ``force`` the swap is one ``rename(2)``, which replaces a missing or empty OUT only: when
  another run filled OUT after the check (two runs started at once), the rename fails, OUT keeps the other run's
  output, this run's complete output is kept beside it (``OUT.<date>-<time>-<pid>``) and an OutputError says where.
  Jackknife checkpoints live beside OUT (``.OUT.checkpoints``) while the run is under way, so an
  interrupted run resumes them, and move into ``OUT/checkpoints`` with the finished run.
- Every file and folder gets the user's umask (``tempfile`` would create them ``0600``/``0700``).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from tscdl_bayes.errors import OutputError, raise_if_interrupted

__all__ = ["atomic_file", "atomic_path", "atomic_dir", "OutputFolder"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _default_mode(path: str | Path, directory: bool = False) -> None:
    """Give ``path`` the mode a plain ``open``/``mkdir`` would have (0666 / 0777 less the umask)."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


@contextlib.contextmanager
def atomic_file(path: str | Path, mode: str = "w") -> Iterator:
    """Open a temporary file beside ``path``; on success move it over ``path``, on error delete it."""
    with atomic_path(path) as tmp:
        with open(tmp, mode) as fh:
            yield fh


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for libraries that write by file name (savefig, to_netcdf)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        _default_mode(tmp)
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


# -- folders ------------------------------------------------------------------------------------------------------------
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system or filesystem cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


def _swap_in(new: Path, path: Path) -> None:
    """Put the folder ``new`` at ``path``, replacing what is there whole."""
    if not path.exists():
        os.rename(new, path)
        return
    if _exchange(new, path):
        shutil.rmtree(new)  # ``new`` now holds the old contents
        return
    old = path.parent / f".{path.name}.old-{os.getpid()}-{os.urandom(4).hex()}"
    os.rename(path, old)
    os.rename(new, path)
    shutil.rmtree(old)


def _move_into_empty(new: Path, path: Path) -> bool:
    """Rename the folder ``new`` to ``path`` if ``path`` is missing or an empty folder, in one atomic step
    (``rename(2)`` replaces an empty folder only); False, with nothing moved, when ``path`` holds anything."""
    for _ in range(2):
        try:
            os.rename(new, path)
            return True
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                raise
            if not (path.is_dir() and not any(path.iterdir())):
                return False
            with contextlib.suppress(OSError):  # an empty folder a system will not rename over (Windows)
                path.rmdir()
    return False


def _keep_beside(new: Path, path: Path) -> Path:
    """Rename the folder ``new`` to a free visible name beside ``path``: ``NAME.<date>-<time>-<pid>``."""
    stem = f"{path.name}.{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    for i in range(100):
        kept = path.parent / (stem if i == 0 else f"{stem}-{i}")
        if _move_into_empty(new, kept):
            return kept
    raise OSError(errno.EEXIST, "no free name beside the output folder", str(path))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _recover(path: Path) -> None:
    """Tidy what a killed run left beside ``path``: restore an old folder renamed away (when ``path`` is missing),
    delete temporary folders of processes that no longer run."""
    if not path.parent.is_dir():
        return
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(tmp|old)-(\d+)-")
    for entry in sorted(path.parent.iterdir()):
        m = pattern.match(entry.name)
        if not m or int(m.group(2)) == os.getpid() or _alive(int(m.group(2))):
            continue
        if m.group(1) == "old" and not path.exists():
            os.rename(entry, path)
        else:
            shutil.rmtree(entry, ignore_errors=True)


def _within(inner: Path, outer: Path) -> bool:
    try:
        inner.resolve().relative_to(outer.resolve())
    except ValueError:
        return False
    return True


class OutputFolder:
    """An output folder written all-or-nothing (see the module docstring); the checks run here, before any work.

    ``protect`` maps a role to a path that OUT must neither be nor hold (``{"the data folder": DATA, "the --fit
    folder": FIT}``), since replacing OUT would delete it. An existing non-empty OUT is refused unless ``force``.

    A folder written inside another one's staging folder (``tscdl compare``'s per-model folders) names ``final``,
    where it will live once the outer folder is swapped in (recorded paths name it; a finished run's checkpoints
    are taken from there), and ``checkpoint_dir``, somewhere outside the staging folder that survives an
    interrupted run (default: beside the folder, ``.NAME.checkpoints``); the finished folder gets a copy, and the
    caller deletes ``checkpoint_dir`` once the outer folder is in place.
    """

    def __init__(self, path: str | Path, *, force: bool = False, protect: dict[str, str | Path | None] | None = None,
                 option: str = "--out", final: str | Path | None = None, checkpoint_dir: str | Path | None = None):
        self.path = Path(path)
        self.final = Path(final) if final is not None else self.path
        self._checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        self.force = force
        if self.path.exists() and not self.path.is_dir():
            raise OutputError(self.path, "exists and is not a folder", f"choose another {option}")
        for role, other in (protect or {}).items():
            if other is None:
                continue
            if _within(Path(other), self.path):
                what = "is" if self.path.resolve() == Path(other).resolve() else "holds"
                raise OutputError(self.path, f"{what} {role} ({other}), which replacing {option} would delete",
                                  "write the outputs to a new folder")
        _recover(self.path)
        if self.path.is_dir() and any(self.path.iterdir()) and not force:
            what = "holds another run" if (self.path / "summary.json").exists() else "is not empty"
            raise OutputError(self.path, what, "choose a new folder, or pass --force to replace it whole")

    @property
    def checkpoints(self) -> Path:
        """Where finished jackknife runs are saved while this run is under way (beside OUT, so they survive an
        interrupted run; a finished OUT's own ``checkpoints/`` is copied in, so ``--force`` resumes them too)."""
        ckpt = self._checkpoints_path()
        done = self.final / "checkpoints"
        if done.is_dir():
            ckpt.mkdir(parents=True, exist_ok=True)
            for f in done.glob("*.json"):
                if not (ckpt / f.name).exists():
                    shutil.copy2(f, ckpt / f.name)
        return ckpt

    def _checkpoints_path(self) -> Path:
        if self._checkpoint_dir is not None:
            return self._checkpoint_dir
        return self.path.parent / f".{self.path.name}.checkpoints"

    @contextlib.contextmanager
    def staging(self) -> Iterator[Path]:
        """A temporary folder beside OUT to write the run into; swapped in for OUT when the block succeeds,
        deleted when it fails."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.tmp-{os.getpid()}-", dir=self.path.parent))
        try:
            _default_mode(tmp, directory=True)
            yield tmp
            ckpt = self._checkpoints_path()
            if ckpt.is_dir() and not (tmp / "checkpoints").exists():
                if self._checkpoint_dir is None:
                    with contextlib.suppress(FileNotFoundError):  # a run beside this one took them first
                        os.rename(ckpt, tmp / "checkpoints")
                else:  # kept until the outer folder is swapped in (its owner deletes it then)
                    shutil.copytree(ckpt, tmp / "checkpoints")
            raise_if_interrupted()  # a Ctrl-C that Python dropped still leaves OUT as it was
            if self.force:
                _swap_in(tmp, self.path)
                return
            if _move_into_empty(tmp, self.path):
                return
            kept = _keep_beside(tmp, self.path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        raise OutputError(self.path, f"was filled by another run while this one ran; this run's complete output "
                                     f"is kept beside it, in {kept}",
                          "compare the two, and pass --force to replace a folder on purpose")


@contextlib.contextmanager
def atomic_dir(path: str | Path, *, overwrite: bool = False, protect: dict | None = None) -> Iterator[Path]:
    """Build a folder under a temporary name and swap it in for ``path`` when the block succeeds.

    An existing non-empty ``path`` is an OutputError unless ``overwrite``; then it is replaced whole at the end.
    """
    with OutputFolder(path, force=overwrite, protect=protect).staging() as tmp:
        yield tmp
