"""Writing a folder as a whole: nothing half-written is ever seen under its name, and a
folder symtrain did not write is never replaced (every folder it writes carries
:data:`MARKER`)."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path


MARKER = ".symtrain"


class NotOurs(FileExistsError):
    """The target exists and was not written by symtrain: it is left alone."""


def _usable(path: Path, what: str) -> bool:
    """Whether ``path`` exists; :class:`NotOurs` if it cannot be one (below a file, a name the
    file system refuses)."""
    try:
        exists = path.exists() or path.is_symlink()
        above = next((q for q in path.parents if q.exists()), None)
    except OSError as err:                   # e.g. a name longer than the file system allows
        raise NotOurs(f"{str(path)[:80]}{'...' if len(str(path)) > 80 else ''}: not a usable output "
                      f"{what} ({err.strerror})") from None
    if above is not None and not above.is_dir():
        raise NotOurs(f"{path}: {above} is a file, not a folder; choose another output {what}")
    if above is not None and not os.access(above, os.W_OK | os.X_OK):
        # a read-only file system or a folder the user may not write: said before the work
        import errno
        code = errno.EROFS if _read_only(above) else errno.EACCES
        raise OSError(code, os.strerror(code), str(above))
    return exists


def _read_only(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def check_replaceable(folder) -> Path:
    """``folder`` as a Path if symtrain may write it (absent, or written by symtrain);
    else :class:`NotOurs` (checked before a long computation as well as at the write).
    Checked under the writers' lock, so another symtrain process swapping the folder in
    (it is absent for a moment) is not taken for a foreign folder."""
    folder = Path(folder)
    if _usable(folder, "folder"):
        with _locked(folder.parent):
            _ours_or_absent(folder)
    return folder


def _ours_or_absent(folder: Path) -> None:
    if os.path.lexists(folder) and not (folder.is_dir() and (folder / MARKER).is_file()):
        raise NotOurs(f"{folder} exists and was not written by symtrain; not replacing it "
                      "(choose another output folder or remove it yourself)")


def csv_rows(path, max_rows: int) -> list:
    """The rows of a CSV text file, at most ``max_rows`` (counted while read, so a huge file
    is refused without being held); ValueError for more, for a field over the csv module's
    limit, or for text that is not UTF-8."""
    import csv
    rows = []
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            for r in csv.reader(fh):
                rows.append(r)
                if len(rows) > max_rows:
                    raise ValueError(f"more than {max_rows} rows")
    except (csv.Error, UnicodeDecodeError) as err:
        raise ValueError(f"not a CSV table of UTF-8 text ({err})") from None
    return rows


FILE_MARKER = "# written by symtrain; replaced by its next run"    # the first line of a single file it writes


def check_replaceable_file(path) -> Path:
    """``path`` as a Path if symtrain may write that single file (absent, or written by
    symtrain: its first line is :data:`FILE_MARKER`); else :class:`NotOurs`."""
    path = Path(path)
    exists = _usable(path, "file")
    try:
        ours = path.is_file() and not path.is_symlink() and _first_line(path) == FILE_MARKER
    except OSError as err:
        raise NotOurs(f"{str(path)[:80]}: not a usable output file ({err.strerror})") from None
    if exists and not ours:
        raise NotOurs(f"{path} exists and was not written by symtrain; not replacing it "
                      "(choose another output file or remove it yourself)")
    return path


def _first_line(path: Path) -> str:
    with open(path, "rb") as fh:
        return fh.readline(len(FILE_MARKER) + 2).decode("utf-8", "replace").rstrip("\r\n")


ARCHIVE_MARKER = b"written by symtrain; replaced by its next run"     # the zip comment of an archive it writes


def check_replaceable_archive(path) -> Path:
    """``path`` as a Path if symtrain may write that zip archive (e.g. an FMU): absent, or
    a zip whose comment is :data:`ARCHIVE_MARKER`; else :class:`NotOurs`."""
    import zipfile
    path = Path(path)
    if _usable(path, "file"):
        try:
            with zipfile.ZipFile(path) as z:
                ours = z.comment == ARCHIVE_MARKER and not path.is_symlink()
        except (OSError, zipfile.BadZipFile):
            ours = False
        if not ours:
            raise NotOurs(f"{path} exists and was not written by symtrain; not replacing it "
                          "(choose another output folder or remove it yourself)")
    return path


@contextmanager
def parent_made(path: Path):
    """``path``'s missing parent folders made for the block; if the block fails, the ones
    made here are removed again where still empty (an interrupted run leaves no trace)."""
    missing = [q for q in reversed(path.parents) if not q.exists()]
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        for q in reversed(missing):
            with contextlib.suppress(OSError):
                q.rmdir()                       # only an empty folder goes
        raise


@contextmanager
def atomic_file(path, mode: str = "w", **kw):
    """A file handle whose content becomes ``path`` in one rename when the block succeeds;
    on failure (a full disk, Ctrl-C) the temporary beside it is removed and ``path`` is as
    it was (a reader never sees half a file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.fchmod(fd, 0o666 & ~mask)          # as an open() would have made it, not mkstemp's 0600
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_replaced_file(path, text: str) -> Path:
    """Write ``text`` to ``path`` as a whole (a temporary file beside it, then one rename),
    :data:`FILE_MARKER` first; a file symtrain did not write is refused (:class:`NotOurs`)."""
    path = check_replaceable_file(path)
    with parent_made(path), atomic_file(path) as fh:
        fh.write(FILE_MARKER + "\n" + text)
    return path


@contextmanager
def replaced_folder(folder):
    """Yield a private temporary folder beside ``folder``; when the block succeeds it
    replaces ``folder`` in one rename (an old ``folder`` is moved aside first and then
    removed).  On failure the temporary folder is removed and ``folder`` is untouched.
    An existing ``folder`` without symtrain's marker (or a file) raises :class:`NotOurs`."""
    folder = check_replaceable(folder)
    with parent_made(folder):
        _sweep_leftovers(folder)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-{os.getpid()}-", dir=folder.parent))
        try:
            yield tmp
            (tmp / MARKER).write_text("written by symtrain; replaced by its next run\n")
            with _locked(folder.parent):          # writers of one folder swap in turn (the last one wins)
                _ours_or_absent(folder)
                if folder.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-{os.getpid()}-", dir=folder.parent))
                    os.replace(folder, old / "previous")
                    os.replace(tmp, folder)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.replace(tmp, folder)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def _locked(directory: Path):
    """An exclusive advisory lock on ``directory`` (flock on its descriptor: nothing is written)."""
    import fcntl
    fd = os.open(directory, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _sweep_leftovers(folder: Path) -> None:
    """Remove what a symtrain process killed while writing ``folder`` left beside it: its
    ``.<name>.tmp-<pid>-*`` and ``.<name>.old-<pid>-*`` folders whose process is gone."""
    import re
    pattern = re.compile(rf"^\.{re.escape(folder.name)}\.(tmp|old)-(\d+)-")
    try:
        entries = list(folder.parent.iterdir())
    except OSError:
        return
    for p in entries:
        m = pattern.match(p.name)
        if m and int(m.group(2)) != os.getpid() and p.is_dir() and not p.is_symlink() and not _alive(int(m.group(2))):
            shutil.rmtree(p, ignore_errors=True)


def plain(x, finite_only: bool = False):
    """``x`` for JSON: numpy scalars and arrays as Python numbers and lists, recursively;
    with ``finite_only`` every non-finite float as None (JSON has no NaN or Infinity: a
    report for other programs), else kept (a result file Python reads back)."""
    import math

    import numpy as np
    if isinstance(x, dict):
        return {k: plain(v, finite_only) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v, finite_only) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist(), finite_only)
    if isinstance(x, np.generic):
        x = x.item()
    if finite_only and isinstance(x, float) and not math.isfinite(x):
        return None
    return x

