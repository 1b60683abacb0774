"""Output files of a command: checked before any work, written atomically, committed together.

A command that writes files (``--save``, ``--plot``, ``-o``, ``--csv``, ``--latex``) declares them
in an :class:`OutputFiles` before it computes anything. Each target is checked at once (its
directory exists, is a directory and is writable; the target is not a directory or a device) by
creating the temporary file it will be written to, beside it. The command writes into that
temporary file (:meth:`OutputFiles.staged`); :meth:`OutputFiles.commit` renames every temporary
file onto its target at the end, and any error removes them all, so that a failing command
leaves neither a partial file nor an earlier output of the same run behind.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from .errors import ProblemError

__all__ = ["OutputFiles", "file_kind"]

#: Prefix of the temporary files and directories staged beside their targets.
STAGING_PREFIX = ".hfo-partial-"


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def file_kind(mode: int) -> str:
    """What a file of ``stat`` mode ``mode`` is, for messages: "a directory", "a named pipe", ..."""
    kinds = (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((kind for test, kind in kinds if test(mode)), "not a regular file")


def _existing_ancestor(path: Path) -> Path:
    """The nearest ancestor of ``path`` (itself excluded) that exists."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


@dataclass
class _Staged:
    target: Path
    temporary: Path
    directory: bool
    merge: bool = False


class OutputFiles:
    """The files and directories one command writes (see the module notes).

    Use it as a context manager: leaving it without :meth:`commit` removes every staged file.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, _Staged] = {}
        self._committed = False

    # -- declaration: check and stage before the work ---------------------------------------------

    def file(self, path: str | Path, option: str, suffixes: Sequence[str] = ()) -> Path:
        """Declare the output file ``path`` of ``option`` and stage it; returns the target path.

        Raises
        ------
        ProblemError
            If the suffix is not one of ``suffixes`` (when given), the target is a directory or
            not a regular file, its directory is missing, not a directory or not writable, or
            another option of the command writes the same file.
        """
        target = self._new_target(path, option)
        if suffixes and target.suffix.lower() not in suffixes:
            listed = ", ".join(suffixes[:-1]) + f" or {suffixes[-1]}" if len(suffixes) > 1 else suffixes[0]
            raise ProblemError(f"{option}: expected a file ending in {listed}, found {str(path)!r}")
        try:
            info = target.stat()
        except FileNotFoundError:
            info = None
        except OSError as error:
            raise ProblemError(f"{option} {path}: cannot write there ({error.strerror})") from None
        if info is not None and not stat.S_ISREG(info.st_mode):
            raise ProblemError(f"{option} {path}: is {file_kind(info.st_mode)}; give the name of a file to write")
        if info is not None and not os.access(target, os.W_OK):
            raise ProblemError(f"{option} {path}: the file exists and is not writable")
        parent = target.parent
        if not parent.exists():
            raise ProblemError(f"{option} {path}: directory {str(parent)!r} does not exist")
        if not parent.is_dir():
            raise ProblemError(f"{option} {path}: {str(parent)!r} is not a directory")
        try:
            handle, name = tempfile.mkstemp(prefix=STAGING_PREFIX, suffix=target.suffix, dir=parent)
        except OSError as error:
            raise ProblemError(f"{option} {path}: cannot write in {str(parent)!r} ({error.strerror})") from None
        os.close(handle)
        self._staged[target] = _Staged(target, Path(name), directory=False)
        return target

    def directory(self, path: str | Path, option: str) -> Path:
        """Declare the output directory ``path`` (created if missing, merged into if present).

        Raises
        ------
        ProblemError
            If ``path`` exists and is not a directory, or it cannot be created or written in.
        """
        target = self._new_target(path, option)
        if target.exists():
            if not target.is_dir():
                raise ProblemError(f"{option}: {str(path)!r} exists and is not a directory (give a directory)")
            base, merge = target, True
        else:
            base, merge = _existing_ancestor(target), False
            if not base.is_dir():
                raise ProblemError(f"{option} {path}: {str(base)!r} is not a directory")
        try:
            name = tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=base)
        except OSError as error:
            raise ProblemError(f"{option} {path}: cannot write in {str(base)!r} ({error.strerror})") from None
        self._staged[target] = _Staged(target, Path(name), directory=True, merge=merge)
        return target

    def _new_target(self, path: str | Path, option: str) -> Path:
        if not str(path).strip():
            raise ProblemError(f"{option}: expected a file name, found an empty string")
        if str(path).endswith(("/", os.sep)):
            raise ProblemError(f"{option} {path}: names a directory; give the name of a file to write")
        target = Path(path)
        if len(os.fsencode(target.name)) > 255 - len(STAGING_PREFIX):
            raise ProblemError(f"{option}: the file name {target.name[:40]!r}... is too long")
        key = Path(os.path.abspath(target))
        if any(Path(os.path.abspath(known)) == key for known in self._staged):
            raise ProblemError(f"{option} {path}: this file is already written by another option")
        return target

    # -- writing and committing -----------------------------------------------------------------

    def staged(self, path: str | Path) -> Path:
        """The temporary file (or directory) to write the declared target ``path`` into."""
        return self._staged[Path(path)].temporary

    def commit(self) -> None:
        """Move every staged file onto its target (directories: created, or merged file by file).

        The targets get the permissions of a newly created file (the umask applied), not the
        private ones of the temporary files.
        """
        for entry in self._staged.values():
            try:
                self._commit(entry)
            except OSError as error:
                raise ProblemError(f"{entry.target}: cannot write the output ({error.strerror})") from None
        self._committed = True

    @staticmethod
    def _commit(entry: _Staged) -> None:
        entry.temporary.chmod((0o777 if entry.directory else 0o666) & ~_UMASK)
        if not entry.directory:
            os.replace(entry.temporary, entry.target)
        elif entry.merge:
            for item in entry.temporary.iterdir():
                destination = entry.target / item.name
                if destination.is_dir() and not destination.is_symlink():
                    shutil.rmtree(destination)
                os.replace(item, destination)
            entry.temporary.rmdir()
        else:
            entry.target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(entry.temporary, entry.target)

    def discard(self) -> None:
        """Remove every staged file that has not been committed."""
        if self._committed:
            return
        for entry in self._staged.values():
            if entry.directory:
                shutil.rmtree(entry.temporary, ignore_errors=True)
            else:
                entry.temporary.unlink(missing_ok=True)
        self._staged.clear()

    def __enter__(self) -> OutputFiles:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.discard()
