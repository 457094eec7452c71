"""Content-addressed kernel cache, outside the repository.

Key = SHA-256 over what shapes the generated binary: the :class:`Structure` (topology,
coupler classes, scheme, smoothing, table sizes), the source of the modules that write
the symbolic model and the C loop, the CasADi version, the compiler's identity and the
flags.  Masses, stiffnesses, locomotive positions and tables are *not* in the key.

Writes are atomic: a kernel is built in a private temporary folder and moved into place
with one ``os.replace``; a per-key file lock makes parallel workers wait for the first
build instead of repeating it.  Location: ``$SYMTRAIN_CACHE`` or
``$XDG_CACHE_HOME/symtrain`` (default ``~/.cache/symtrain``).
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import time
import uuid
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import casadi as ca

from ..options import CompileOptions, Structure

_PKG = Path(__file__).resolve().parent.parent
# modules whose text changes the generated code or the C loop
_SOURCES = ("components", "model.py", "schemes.py", "options.py", "codegen/runner.c",
            "codegen/kernel.py")
STALE_SECONDS = 3600  # leftover temp folders older than this belong to dead processes


def cache_dir() -> Path:
    env = os.environ.get("SYMTRAIN_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "symtrain"


@lru_cache(maxsize=None)
def source_digest() -> str:
    h = hashlib.sha256()
    for rel in _SOURCES:
        p = _PKG / rel
        files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(_PKG)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@lru_cache(maxsize=None)
def compiler_identity(compiler: str) -> str:
    """``<resolved path> | <first line of --version>``, or '' when there is no compiler."""
    path = shutil.which(compiler)
    if not path:
        return ""
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{os.path.realpath(path)} | {out.splitlines()[0] if out else ''}"


def kernel_key(structure: Structure, opts: CompileOptions) -> str:
    ident = {
        "structure": dataclasses.asdict(structure),
        "casadi": ca.__version__,
        "compiler": compiler_identity(opts.compiler),
        "flags": list(opts.flags),
        "source": source_digest(),
    }
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


@contextmanager
def locked(path: Path):
    """Exclusive advisory lock on ``path`` (created if needed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def sweep_stale(root: Path) -> None:
    """Remove temp build folders of dead builds (only old ones: another process may be
    building right now)."""
    now = time.time()
    for p in root.glob("tmp-*"):
        try:
            if now - p.stat().st_mtime > STALE_SECONDS:
                shutil.rmtree(p, ignore_errors=True)
        except FileNotFoundError:
            pass


def build_library(key: str, functions, options: CompileOptions, *, extra_sources=(), defines=(),
                  manifest: dict | None = None) -> tuple[Path, bool]:
    """Generate C for ``functions`` (CasADi Functions, named uniquely by the caller), compile
    it with ``extra_sources`` into ``<cache>/<key[:16]>/lib.so`` and return (path, built_now).

    Safe under parallel processes: a per-key lock, a private temporary folder, one atomic
    ``os.replace`` of the finished folder.  CasADi's entry points stay exported
    (``GCC_HASCLASSVISIBILITY``) while its helpers are hidden by ``-fvisibility=hidden``.
    """
    root = cache_dir()
    folder = root / key[:16]
    so = folder / "lib.so"
    if so.exists():
        return so, False
    root.mkdir(parents=True, exist_ok=True)
    with locked(root / f"{key[:16]}.lock"):
        if so.exists():                      # another process built it while we waited
            return so, False
        t0 = time.time()
        sweep_stale(root)
        tmp = Path(tempfile.mkdtemp(prefix=f"tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}-", dir=root))
        try:
            gen = f"symtrain_{key[:12]}_gen"   # CasADi names its exported helpers after the file
            cg = ca.CodeGenerator(f"{gen}.c", {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(str(tmp) + os.sep)
            cmd = [options.compiler, *options.flags, "-DGCC_HASCLASSVISIBILITY", *defines,
                   "-o", str(tmp / "lib.so"), str(tmp / f"{gen}.c"), *map(str, extra_sources), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"C compilation failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
            info = {"key": key, "casadi": ca.__version__, "compiler": compiler_identity(options.compiler),
                    "flags": list(options.flags), "command": cmd, "build_seconds": time.time() - t0,
                    **(manifest or {})}
            (tmp / "manifest.json").write_text(json.dumps(info, indent=1, default=str))
            if folder.exists():              # a half-finished folder from a crash: no lib.so
                shutil.rmtree(folder, ignore_errors=True)
            os.replace(tmp, folder)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return so, True
