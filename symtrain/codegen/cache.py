"""The one compile cache: CasADi Functions (+ hand-written C) -> a verified shared library.

Identity is what is compiled.  The key of a :class:`Bundle` is the SHA-256 of

* the C that CasADi generates for its Functions (under a placeholder prefix),
* the generated header and the hand-written loop sources compiled with them,
* the CasADi version, the compiler's identity (resolved path + ``--version``) and flags.

So a change to any law, to the assembly of the model or to the loop changes the key, and
runtime data (masses, stiffnesses, tables) never does — nothing here keeps a list of
source files.  Exported symbols carry the prefix ``symtrain_<key16>_``, so several
libraries live in one process.

Entries live in ``$SYMTRAIN_CACHE`` (default ``$XDG_CACHE_HOME/symtrain`` or
``~/.cache/symtrain``), one folder per key.  A build happens in a private temporary
folder under a per-key file lock and is moved into place with one ``os.replace``.  Each
entry's ``manifest.json`` records its key, its library's file name and SHA-256; an entry whose
manifest, checksum, loading or symbols disagree (truncated, garbage, another key's
library) is reported in one line, removed and rebuilt.  :data:`_LOADED` is the only
in-process memo of compiled artefacts.
"""
from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Callable

import casadi as ca

from symtrain.core.options import CompileOptions
from symtrain.core.process import compiler_child

STALE_SECONDS = 3600  # leftover temp folders older than this belong to dead builds
LOCK_TIMEOUT = 900    # [s] waiting for another process's build of the same key
_TMP = re.compile(r"^tmp-\d+-[0-9a-f]{8}-[A-Za-z0-9_]{8}$")   # the build folders _build names
PLACEHOLDER = "symtrain_0000000000000000_"
MANIFEST = "manifest.json"


class CompilerMissing(RuntimeError):
    """No C compiler: callers fall back to CasADi's virtual machine."""


class BuildError(RuntimeError):
    """The C compiler rejected the generated code."""


class BuildTimeout(BuildError):
    """Another process held a kernel's build lock too long (it is still building, or hangs)."""


def cache_dir() -> Path:
    env = os.environ.get("SYMTRAIN_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "symtrain"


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


@dataclass(frozen=True, eq=False)
class Bundle:
    """What is compiled into one library.

    Parameters
    ----------
    label : str
        What it is, for messages (``"train kernel"``).
    functions : tuple of (role, Function)
        CasADi Functions; each is exported as ``<prefix><role>``.
    sources : tuple of Path
        Hand-written C compiled with them (e.g. the time loop).
    header : callable, optional
        ``header(prefix, functions) -> str``: a generated header the sources include
        (written as ``header_name``).
    exports : tuple of str
        Further roles the sources define (``"run"``): checked when the library is loaded.
    link : tuple of Path
        Compiled libraries the generated code calls (black-box components: CasADi's
        external-function interface); linked, with their directory as run path, and their
        bytes are part of the key.
    generated : callable, optional
        ``generated(prefix) -> {file name: C}``: further generated translation units (the
        lane version of a Function, :mod:`symtrain.codegen.lanes`), part of the key like
        the rest.
    """

    label: str
    functions: tuple[tuple[str, ca.Function], ...]
    sources: tuple[Path, ...] = ()
    header: Callable[[str, dict], str] | None = None
    header_name: str = "symtrain_loop.h"
    exports: tuple[str, ...] = ()
    link: tuple[Path, ...] = ()
    generated: Callable[[str], dict[str, str]] | None = None

    def link_flags(self) -> list[str]:
        out = []
        for lib in self.link:
            lib = Path(lib).resolve()      # by name, so the dependency is not a path
            out += [f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}"]
        return out

    def files(self, prefix: str) -> dict[str, str]:
        """Every file of the translation units for ``prefix``: generated C, header, sources."""
        gen = f"{prefix}gen"
        cg = ca.CodeGenerator(f"{gen}.c", {"with_header": False})
        named = {}
        for role, f in self.functions:
            named[role] = renamed(f, symbol_name(prefix, role))
            cg.add(named[role])
        out = {f"{gen}.c": cg.dump()}
        if self.header is not None:     # from the Functions as generated (work sizes, names)
            out[self.header_name] = self.header(prefix, named)
        for src in self.sources:
            out[Path(src).name] = Path(src).read_text()
        if self.generated is not None:
            out.update(self.generated(prefix))
        return out

    def key(self, options: CompileOptions) -> str:
        return _key(self, options)

    @cached_property
    def _placeholder_digest(self) -> str:
        h = hashlib.sha256()
        for name, text in sorted(self.files(PLACEHOLDER).items()):
            h.update(name.encode() + b"\0" + text.encode() + b"\0")
        for lib in self.link:
            h.update(b"link\0" + Path(lib).read_bytes() + b"\0")
        return h.hexdigest()


def _key(bundle: Bundle, options: CompileOptions) -> str:
    ident = {"code": bundle._placeholder_digest, "casadi": ca.__version__,
             "compiler": compiler_identity(options.compiler), "flags": list(options.flags)}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def prefix_of(key: str) -> str:
    return f"symtrain_{key[:16]}_"


def symbol_name(prefix: str, role: str) -> str:
    """The exported name of ``role``: ``<prefix><role>``, except that a role ``jac_<r>``
    is exported as ``jac_<prefix><r>``, the name under which CasADi's external-function
    loader finds the Jacobian of ``<prefix><r>`` (so compiled derivatives are used)."""
    return f"jac_{prefix}{role[4:]}" if role.startswith("jac_") else prefix + role


def renamed(f: ca.Function, name: str) -> ca.Function:
    ins = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, ins, f.call(ins), f.name_in(), f.name_out())


@dataclass
class Library:
    """A loaded, verified library of one bundle."""

    key: str
    path: Path
    built_now: bool
    build_seconds: float
    cdll: ctypes.CDLL = field(repr=False)

    @property
    def prefix(self) -> str:
        return prefix_of(self.key)

    @property
    def folder(self) -> Path:
        return self.path.parent

    def symbol(self, role: str):
        return getattr(self.cdll, symbol_name(self.prefix, role))

    def external(self, role: str) -> ca.Function:
        """The CasADi Function ``role`` evaluated from this library."""
        return ca.external(symbol_name(self.prefix, role), str(self.path))


_LOADED: dict[str, Library] = {}
_STATS = {"builds": 0}


def builds() -> int:
    """C compilations done by this process (a study checks it equals its structures)."""
    return _STATS["builds"]


def require_compiler(options: CompileOptions) -> None:
    """Raise :class:`CompilerMissing` if ``options.compiler`` is not there."""
    if not compiler_identity(options.compiler):
        raise CompilerMissing(f"C compiler {options.compiler!r} not found")


def compile_bundle(bundle: Bundle, options: CompileOptions = CompileOptions()) -> Library:
    """The library of ``bundle``: from memory, from a verified cache entry, or built now.

    Raises :class:`CompilerMissing` without a compiler and :class:`BuildError` if the
    compiler fails.
    """
    require_compiler(options)
    key = bundle.key(options)
    lib = _LOADED.get(key)
    if lib is not None:
        return lib
    root = cache_dir()
    folder = root / key[:24]
    lib = _open_entry(bundle, key, folder, report=True)
    if lib is None:
        try:
            lib = _build_locked(bundle, key, root, options)
        except OSError as err:
            if err.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
                raise
            # a shared read-only cache without this kernel: build it privately, not kept
            private = _private_root()
            print(f"symtrain: kernel cache {root} is not writable ({err.strerror}); building in "
                  f"{private} for this process only (set SYMTRAIN_CACHE to a writable folder)",
                  file=sys.stderr)
            lib = _build_locked(bundle, key, private, options)
    _LOADED[key] = lib
    return lib


def _build_locked(bundle: Bundle, key: str, root: Path, options: CompileOptions) -> Library:
    folder = root / key[:24]
    root.mkdir(parents=True, exist_ok=True)
    with locked(root / f"{key[:24]}.lock"):
        lib = _open_entry(bundle, key, folder, report=False)   # built while we waited?
        if lib is None:
            t0 = time.perf_counter()
            _build(bundle, key, folder, options)
            lib = _open_entry(bundle, key, folder, report=True)
            if lib is None:
                raise BuildError(f"{bundle.label}: the library just built in {folder} does not load")
            lib.built_now, lib.build_seconds = True, time.perf_counter() - t0
            _STATS["builds"] += 1
    return lib


_PRIVATE: list[Path] = []


def _private_root() -> Path:
    """A per-process build folder, removed at exit (used when the cache is read-only)."""
    if not _PRIVATE:
        import atexit
        _PRIVATE.append(Path(tempfile.mkdtemp(prefix="symtrain-kernels-")))
        atexit.register(shutil.rmtree, _PRIVATE[0], True)
    return _PRIVATE[0]


def _open_entry(bundle: Bundle, key: str, folder: Path, report: bool) -> Library | None:
    """The entry's library if it is complete and verified; a bad entry is reported in one
    line and removed (it is rebuilt by the caller)."""
    man = folder / MANIFEST
    if not folder.exists():
        return None
    problem, so = _verify(key, folder, man)
    lib = None
    if problem is None:
        try:
            cdll = ctypes.CDLL(str(so))
        except OSError as err:
            problem = f"does not load ({str(err).splitlines()[0][:200]})"
        else:
            pre = prefix_of(key)
            roles = [r for r, _ in bundle.functions] + list(bundle.exports)
            missing = [symbol_name(pre, r) for r in roles if not hasattr(cdll, symbol_name(pre, r))]
            if missing:
                problem = f"lacks the symbols {', '.join(missing)}"
            else:
                lib = Library(key, so, False, 0.0, cdll)
    if problem is not None:
        print(f"symtrain: cache entry {folder} {problem}; removing and rebuilding it", file=sys.stderr)
        shutil.rmtree(folder, ignore_errors=True)
        return None
    return lib


def _verify(key: str, folder: Path, man: Path) -> tuple[str | None, Path | None]:
    """(problem or None, library path).  The whole file is hashed before it is loaded: a
    truncated library mapped by dlopen would fault (SIGBUS) instead of failing."""
    try:
        info = json.loads(man.read_text())
    except (OSError, ValueError) as err:
        return f"has no readable manifest ({type(err).__name__})", None
    if not isinstance(info, dict) or info.get("key") != key:
        return "belongs to another key (foreign manifest)", None
    name = info.get("library")
    if not isinstance(name, str) or Path(name).name != name or not name.endswith(".so"):
        return "has a manifest without a library name", None
    so = folder / name
    try:
        data = so.read_bytes()
    except OSError as err:
        return f"cannot be read ({err.strerror})", None
    if len(data) != info.get("size") or hashlib.sha256(data).hexdigest() != info.get("sha256"):
        return "is corrupt (size or checksum differ from its manifest)", None
    return None, so


@contextmanager
def locked(path: Path, timeout: float = LOCK_TIMEOUT):
    """Exclusive advisory lock on ``path`` (created if needed); :class:`BuildError` if
    another process holds it for longer than ``timeout`` seconds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        t0 = time.monotonic()
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() - t0 > timeout:
                    raise BuildTimeout(f"waited {timeout:g} s for {path}: another process is still "
                                     "building this kernel (or hangs); try again later") from None
                time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def sweep_stale(root: Path) -> None:
    """Remove temp build folders of dead builds: only folders named as :func:`_build` names
    them, and only old ones (another process may be building right now)."""
    now = time.time()
    for p in root.glob("tmp-*"):
        if not (_TMP.match(p.name) and p.is_dir() and not p.is_symlink()):
            continue
        try:
            if now - p.stat().st_mtime > STALE_SECONDS:
                shutil.rmtree(p, ignore_errors=True)
        except FileNotFoundError:
            pass


def _compiled(bundle: Bundle, cmds: list) -> None:
    """Run the compiler commands ``cmds`` side by side; a failure raises :class:`BuildError`
    with the first failed command's messages.  Interrupted, the compilers are ended."""
    procs = []
    try:
        for c in cmds:
            procs.append(subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                          preexec_fn=compiler_child))
        done = [p.communicate() for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for c, p, (_, err) in zip(cmds, procs, done):
        if p.returncode != 0:
            raise BuildError(f"{bundle.label}: C compilation failed ({' '.join(c)}):\n{err[-4000:]}")


def _build(bundle: Bundle, key: str, folder: Path, options: CompileOptions) -> None:
    root = folder.parent
    sweep_stale(root)
    tmp = Path(tempfile.mkdtemp(prefix=f"tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}-", dir=root))
    try:
        prefix = prefix_of(key)
        files = bundle.files(prefix)
        for name, text in files.items():
            (tmp / name).write_text(text)
        units = [str(tmp / n) for n in files if n.endswith(".c")]
        # a fresh file name per build: the dynamic loader matches loaded libraries by path,
        # so a rebuilt entry must not reuse the name of one this process may have mapped
        lib_name = f"lib-{uuid.uuid4().hex[:12]}.so"
        # CasADi's entry points stay exported (GCC_HASCLASSVISIBILITY) while its helpers are
        # hidden by -fvisibility=hidden
        cmd = [options.compiler, *options.flags, "-DGCC_HASCLASSVISIBILITY", f"-I{tmp}",
               "-o", str(tmp / lib_name), *units, *bundle.link_flags(), "-lm"]
        compile_cmds = []
        if len(units) == 1:
            _compiled(bundle, [cmd])
        else:
            # the translation units compiled side by side (at most one per core), then
            # linked: the same objects as one command compiling them in turn
            objs = [u[:-2] + ".o" for u in units]
            flags = [f for f in options.flags if f != "-shared"]
            compile_cmds = [[options.compiler, *flags, "-DGCC_HASCLASSVISIBILITY", f"-I{tmp}", "-c", u, "-o", o]
                            for u, o in zip(units, objs)]
            cores = max(1, os.cpu_count() or 1)
            for first in range(0, len(compile_cmds), cores):
                _compiled(bundle, compile_cmds[first:first + cores])
            cmd = [options.compiler, *options.flags, "-o", str(tmp / lib_name), *objs, *bundle.link_flags(), "-lm"]
            _compiled(bundle, [cmd])
            for o in objs:                 # (linked into the library: not part of the entry)
                os.unlink(o)
        data = (tmp / lib_name).read_bytes()
        info = {"key": key, "label": bundle.label, "prefix": prefix, "library": lib_name,
                "sha256": hashlib.sha256(data).hexdigest(), "size": len(data),
                "casadi": ca.__version__, "compiler": compiler_identity(options.compiler),
                "flags": list(options.flags), "command": cmd, "compile": compile_cmds,
                "roles": [r for r, _ in bundle.functions] + list(bundle.exports)}
        (tmp / MANIFEST).write_text(json.dumps(info, indent=1))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)     # mkdtemp makes 0700: a shared cache must be readable
        if folder.exists():              # a bad entry left by a crash or a corruption
            shutil.rmtree(folder, ignore_errors=True)
        os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


__all__ = ["Bundle", "Library", "compile_bundle", "require_compiler", "builds", "cache_dir", "compiler_identity",
           "prefix_of", "CompilerMissing", "BuildError", "BuildTimeout"]
