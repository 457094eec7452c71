import os
import shutil

import pytest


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
    from symtrain import simulator
    from symtrain.codegen.kernel import Kernel
    monkeypatch.setenv("SYMTRAIN_CACHE", str(tmp_path / "cache"))
    saved_lib, saved_k = dict(Kernel._loaded), dict(simulator._KERNELS)
    Kernel._loaded.clear()
    simulator._KERNELS.clear()
    yield tmp_path / "cache"
    Kernel._loaded.clear()
    Kernel._loaded.update(saved_lib)
    simulator._KERNELS.clear()
    simulator._KERNELS.update(saved_k)


requires_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
