"""Child processes never outlive the process that started them.

On Linux a child asks the kernel for a signal when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); a compiler started for a kernel build and a study's worker
processes use it, so killing symtrain (even with SIGKILL) leaves nothing running.  On other
systems this is a no-op.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> None:
    """Ask to receive ``sig`` when the parent exits (call it in the child)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:      # the parent died before the request took effect
        os.kill(os.getpid(), sig)


def compiler_child() -> None:
    """``preexec_fn`` of a compiler: it dies with its parent, and a Ctrl-C (sent to the
    whole process group) ends it and its passes, also when it was started by a study
    worker, which ignores SIGINT (an ignored signal stays ignored across exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    die_with_parent()


def _quiet_exit(signum, frame):
    os._exit(128 + signum)


def quiet_worker() -> None:
    """A pool worker's initialiser: it dies with its parent, and a Ctrl-C (which a terminal
    sends to the whole process group) ends it without a traceback of its own: the parent
    says "interrupted" once."""
    die_with_parent()
    signal.signal(signal.SIGINT, _quiet_exit)
