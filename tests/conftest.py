import os
import shutil
import signal

import pytest

# Ctrl-C as a terminal delivers it, also when the suite itself was started in the background
# (a shell's background job inherits SIGINT ignored, and so would every command it starts)
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    """All kernels of the test session go to a fresh cache (never the user's)."""
    d = tmp_path_factory.mktemp("kernel-cache")
    old = os.environ.get("SYMTRAIN_CACHE")
    os.environ["SYMTRAIN_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("SYMTRAIN_CACHE", None)
    else:
        os.environ["SYMTRAIN_CACHE"] = old


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """An empty cache directory and no in-process kernels, for cache hit/miss tests."""
    from symtrain.codegen import cache
    monkeypatch.setenv("SYMTRAIN_CACHE", str(tmp_path / "cache"))
    saved = dict(cache._LOADED)
    cache._LOADED.clear()
    yield tmp_path / "cache"
    cache._LOADED.clear()
    cache._LOADED.update(saved)


requires_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
