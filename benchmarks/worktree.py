"""The other revision of a side-by-side benchmark: checked out with ``git worktree`` into a
temporary folder, which also holds the trees' kernel caches; both removed at the end."""
from __future__ import annotations

import contextlib
import shutil
import signal
import subprocess
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def revision_parser(doc: str, default: str):
    """The command line of a side-by-side benchmark: the other revision ``rev`` (default
    ``default``), described by the first line of the benchmark's ``doc``."""
    import argparse
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("rev", nargs="?", default=default)
    return ap


@contextlib.contextmanager
def other_revision(rev: str, prefix: str):
    """``(tmp, tree)``: a scratch folder and ``rev`` checked out in it.  Both are removed
    also when the benchmark is stopped by SIGTERM (``kill``), as by Ctrl-C (in the main
    thread, where a signal handler can be set; a second SIGTERM during the clean-up is
    ignored so that the clean-up finishes)."""
    def stop(signum, frame):
        raise SystemExit(128 + signum)
    main = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGTERM) if main else None
    tmp = None
    try:
        if main:
            signal.signal(signal.SIGTERM, stop)
        tmp = Path(tempfile.mkdtemp(prefix=prefix))
        tree = tmp / "tree"
        got = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev],
                             capture_output=True, text=True)
        if got.returncode:
            raise SystemExit(f"{rev}: cannot be checked out beside this tree "
                             f"({(got.stderr.strip().splitlines() or ['git worktree add failed'])[-1]})")
        yield tmp, tree
    finally:
        if main:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if tmp is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "tree")],
                           capture_output=True)
            shutil.rmtree(tmp, ignore_errors=True)
        if main:
            signal.signal(signal.SIGTERM, old if old is not None else signal.SIG_DFL)


@contextlib.contextmanager
def side_by_side(rev: str, prefix: str):
    """``{rev: its checkout, "this tree": ROOT}``, the checkout removed at the end."""
    with other_revision(rev, prefix) as (_, tree):
        yield {rev: tree, "this tree": ROOT}
