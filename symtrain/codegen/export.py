"""Write a compiled bundle's sources into a standalone folder (no Python needed to build it).

:func:`write_sources` writes exactly the translation units the cache would compile for the
bundle (same prefix, same generated header), plus caller-given files (data, a harness, a
Makefile), into a temporary folder that replaces ``folder`` in one rename.  What the files
mean for a train is decided by the caller (:mod:`symtrain.simulation.export`).
"""
from __future__ import annotations

from pathlib import Path

from symtrain.codegen.cache import Bundle, prefix_of
from symtrain.core.files import replaced_folder
from symtrain.core.options import CompileOptions

def write_sources(bundle: Bundle, folder: Path, extra: dict, options: CompileOptions = CompileOptions()) -> str:
    """Write ``bundle``'s C and ``extra`` ({name: str | bytes}) into ``folder``; return the key.

    An existing ``folder`` is replaced only if symtrain wrote it (see :mod:`symtrain.core.files`).
    """
    folder = Path(folder)
    key = bundle.key(options)
    files = {**bundle.files(prefix_of(key)), **extra}
    with replaced_folder(folder) as tmp:
        for name, data in files.items():
            if Path(name).name != name or name in ("", ".", ".."):
                raise ValueError(f"bad file name {name!r}")
            (tmp / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    return key


__all__ = ["write_sources"]
