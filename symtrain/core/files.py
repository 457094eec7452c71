"""Writing a folder as a whole: nothing half-written is ever seen under its name, and a
folder symtrain did not write is never replaced (every folder it writes carries
:data:`MARKER`)."""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path


MARKER = ".symtrain"


class NotOurs(FileExistsError):
    """The target exists and was not written by symtrain: it is left alone."""


def check_replaceable(folder) -> Path:
    """``folder`` as a Path if symtrain may write it (absent, or written by symtrain);
    else :class:`NotOurs` (checked before a long computation as well as at the write)."""
    folder = Path(folder)
    try:
        exists = folder.exists()
        above = next((q for q in folder.parents if q.exists()), None)
    except OSError as err:                   # e.g. a name longer than the file system allows
        raise NotOurs(f"{str(folder)[:80]}{'...' if len(str(folder)) > 80 else ''}: not a usable output "
                      f"folder ({err.strerror})") from None
    if above is not None and not above.is_dir():
        raise NotOurs(f"{folder}: {above} is a file, not a folder; choose another output folder")
    if exists and not (folder.is_dir() and (folder / MARKER).is_file()):
        raise NotOurs(f"{folder} exists and was not written by symtrain; not replacing it "
                      "(choose another output folder or remove it yourself)")
    return folder


@contextmanager
def replaced_folder(folder):
    """Yield a private temporary folder beside ``folder``; when the block succeeds it
    replaces ``folder`` in one rename (an old ``folder`` is moved aside first and then
    removed).  On failure the temporary folder is removed and ``folder`` is untouched.
    An existing ``folder`` without symtrain's marker (or a file) raises :class:`NotOurs`."""
    folder = check_replaceable(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    try:
        yield tmp
        (tmp / MARKER).write_text("written by symtrain; replaced by its next run\n")
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=folder.parent))
            os.replace(folder, old / "previous")
            os.replace(tmp, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
