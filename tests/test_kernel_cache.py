"""Compiled kernels whose callees live in other files recompile when those files change
(:func:`optnav.provenance.cache_keyed_on`): numba keys an on-disk cache on one file only."""

from __future__ import annotations

import importlib.util
import sys

from numba import njit
from numba.core.caching import FunctionCache

from optnav.provenance import cache_keyed_on


def _module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_a_dependency_edit_recompiles_the_kernel(tmp_path):
    kern = tmp_path / "kc_kernel.py"
    kern.write_text("def f(x):\n    return x + 1\n")
    dep = tmp_path / "kc_dep.py"
    mod = _module(kern, "kc_kernel")

    def keyed(text):
        dep.write_text(text)
        return cache_keyed_on(njit(cache=True)(mod.f), _module(dep, "kc_dep"))

    first = keyed("A = 1\n")
    assert first(1) == 2 and sum(first.stats.cache_misses.values()) == 1  # compiled and saved
    again = keyed("A = 1\n")
    assert again(1) == 2 and sum(again.stats.cache_hits.values()) == 1  # the same sources: loaded
    edited = keyed("A = 2\n")
    assert edited(1) == 2 and sum(edited.stats.cache_misses.values()) == 1 and not edited.stats.cache_hits  # recompiled


def test_the_cross_file_kernels_are_keyed_on_their_callees():
    from optnav.navigators import tracking_kernel
    from optnav.sim2d import world_kernels

    for disp in (world_kernels.tick, tracking_kernel.tick):
        own = FunctionCache(disp.py_func)._cache_file._source_stamp  # numba's own key: the kernel's file alone
        assert disp._cache._cache_file._source_stamp != own
