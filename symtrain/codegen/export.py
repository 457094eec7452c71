"""Write a compiled bundle's sources into a standalone folder (no Python needed to build it).

:func:`write_sources` writes exactly the translation units the cache would compile for the
bundle (same prefix, same generated header), plus caller-given files (data, a harness, a
Makefile), into a temporary folder that replaces ``folder`` in one rename.  What the files
mean for a train is decided by the caller (:mod:`symtrain.simulation.export`).
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from symtrain.codegen.cache import Bundle, prefix_of
from symtrain.core.options import CompileOptions

MARKER = ".symtrain-export"   # a folder with this file was written by symtrain


def write_sources(bundle: Bundle, folder: Path, extra: dict, options: CompileOptions = CompileOptions()) -> str:
    """Write ``bundle``'s C and ``extra`` ({name: str | bytes}) into ``folder``; return the key.

    An existing ``folder`` is replaced only if symtrain wrote it (it holds :data:`MARKER`).
    """
    folder = Path(folder)
    if folder.exists() and not (folder / MARKER).exists():
        raise FileExistsError(f"{folder} exists and was not written by symtrain; not replacing it")
    key = bundle.key(options)
    files = {**bundle.files(prefix_of(key)), **extra, MARKER: key + "\n"}
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    try:
        for name, data in files.items():
            if Path(name).name != name or name in ("", ".", ".."):
                raise ValueError(f"bad file name {name!r}")
            (tmp / name).write_bytes(data if isinstance(data, bytes) else data.encode())
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=folder.parent))
            os.replace(folder, old / "x")
            os.replace(tmp, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return key


__all__ = ["write_sources", "MARKER"]
