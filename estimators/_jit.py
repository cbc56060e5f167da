"""One source for every numeric kernel of :mod:`estimators`: compiled by numba, or interpreted.

The kernels (the per-sample recursion of the identifiers, the model extractions, the
observers' and filters' steps) are written once, as plain Python on NumPy arrays and floats in
the subset numba compiles (loops, scalar arithmetic, small array allocations). The modules that
hold them list them in ``KERNELS`` and give the signatures of the ones called from Python in
``signatures(types)``:

``kernels()``
    The kernels for the hot paths: compiled (numba ``njit``, ``cache=True``, ``nogil=True``) on
    the first call in a process, or the same Python functions interpreted when numba is absent,
    ``FXBENCH_NO_NUMBA=1`` is set, or compilation fails (with a warning). Both run the same
    operations in the same order on IEEE doubles, so their results agree to the last bits
    (tested; the transcendental functions may differ by an ulp between libm and LLVM).
``interpreted()``
    Always the Python functions (tests compare both paths in one process).

The compiled copies live in their own namespaces (copies of the modules' globals in which each
kernel is replaced by its compiled dispatcher), so the module functions themselves stay plain
Python. numba's on-disk cache checks only the source file of the function it loads, not the
files of the kernels it calls; the cache of these kernels is therefore kept in a directory named
after a hash of all kernel sources (``estimators/__pycache__/numba-<hash>``, or below
``NUMBA_CACHE_DIR`` when that is set), so editing any kernel module recompiles every kernel.
Compilation is lazy: nothing imports numba before the first :func:`kernels` call.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import sys
import threading
import time
import types
import warnings
from pathlib import Path
from typing import Any

__all__ = ["kernels", "interpreted", "numba_enabled", "compile_seconds", "KERNEL_MODULES", "KernelUser"]

#: the modules whose ``KERNELS`` make up the kernel namespaces (callees before callers is not
#: needed: every kernel is replaced by its dispatcher before any is compiled)
KERNEL_MODULES = (
    "estimators._rec_state",
    "estimators._rec_update",
    "estimators._rec_extract",
    "estimators._structured_kernels",
    "estimators._dense_kernels",
    "estimators._filter_kernels",
    "estimators._regression_kernels",
    "estimators._online_kernels",
    "estimators._lin2_kernels",
    "estimators._adapt_kernels",
    "estimators._batch_kernels",
    "estimators._feed_kernels",
)

_lock = threading.Lock()
_compiled: types.SimpleNamespace | None = None
_interpreted: types.SimpleNamespace | None = None
_tried = False
_compile_seconds: float | None = None


class KernelUser:
    """Base of the classes whose state arrays the kernels update: the kernels looked up on
    first use (attribute ``_kern``, None until then and after copying or unpickling)."""

    _kern: types.SimpleNamespace | None = None

    def _kernels(self) -> types.SimpleNamespace:
        """The kernels (:func:`kernels`, looked up on first use)."""
        if self._kern is None:
            self._kern = kernels()
        return self._kern

    @property
    def compiled(self) -> bool:
        """Whether the compiled kernels run this identifier (known after the first update)."""
        return self._kern is not None and self._kern.compiled


def numba_enabled() -> bool:
    """Whether the compiled path may be used (numba importable, ``FXBENCH_NO_NUMBA`` unset)."""
    if os.environ.get("FXBENCH_NO_NUMBA", "").strip() not in ("", "0"):
        return False
    try:
        import numba  # noqa: F401
    except Exception:  # pragma: no cover - numba absent or broken
        return False
    return True


def compile_seconds() -> float | None:
    """Wall time [s] the first :func:`kernels` spent loading/compiling (None: not yet)."""
    return _compile_seconds


def _modules() -> list[types.ModuleType]:
    return [importlib.import_module(name) for name in KERNEL_MODULES]


def interpreted() -> types.SimpleNamespace:
    """Every kernel as the plain Python function (attribute ``compiled`` is False)."""
    global _interpreted
    if _interpreted is None:
        ns = {name: getattr(mod, name) for mod in _modules() for name in mod.KERNELS}
        _interpreted = types.SimpleNamespace(compiled=False, **ns)
    return _interpreted


def kernels() -> types.SimpleNamespace:
    """The kernels: compiled when numba is usable (first call compiles or loads the cache),
    else :func:`interpreted`. Attribute ``compiled`` tells which."""
    global _compiled, _tried
    if _tried:
        return _compiled or interpreted()
    with _lock:
        if not _tried:
            if numba_enabled():
                try:
                    _compiled = _compile()
                except Exception as exc:  # pragma: no cover - a numba/numpy combination that fails
                    warnings.warn(
                        f"estimators: compiling the numba kernels failed ({exc!r}); running them "
                        "interpreted (set FXBENCH_NO_NUMBA=1 to skip the attempt)",
                        RuntimeWarning,
                        stacklevel=3,
                    )
            _tried = True
    return _compiled or interpreted()


def _source_hash(mods: list[types.ModuleType]) -> str:
    h = hashlib.sha256()
    for mod in mods:
        if mod.__file__ is None:
            raise RuntimeError(f"kernel module {mod.__name__} has no source file to hash")
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:16]


def _cache_dir(mods: list[types.ModuleType]) -> str:
    """Cache directory of this set of kernel sources; stale siblings are removed."""
    import numba

    tag = f"numba-{_source_hash(mods)}"
    user = numba.config.CACHE_DIR
    base = Path(user) / "fxbench" if user else Path(__file__).resolve().parent / "__pycache__"
    try:
        base.mkdir(parents=True, exist_ok=True)
        if not os.access(base, os.W_OK):
            raise PermissionError(base)
    except OSError:
        base = Path(os.path.expanduser("~")) / ".cache" / "fxbench"
        base.mkdir(parents=True, exist_ok=True)
    for old in base.glob("numba-*"):
        if old.name != tag:
            shutil.rmtree(old, ignore_errors=True)
    return str(base / tag)


def _compile() -> types.SimpleNamespace:
    """Compiled dispatchers of every kernel (loaded from the cache when it is current)."""
    global _compile_seconds
    import numba
    from numba import types as nt

    t0 = time.perf_counter()
    mods = _modules()
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = _cache_dir(mods)
    try:
        table: dict[object, Any] = {}  # kernel -> its numba dispatcher
        spaces = []
        for mod in mods:
            space = dict(vars(mod))
            spaces.append(space)
            for name in mod.KERNELS:
                fn = getattr(mod, name)
                copy = types.FunctionType(fn.__code__, space, fn.__name__, fn.__defaults__, fn.__closure__)
                copy.__module__, copy.__qualname__ = fn.__module__, fn.__qualname__
                table[fn] = numba.njit(cache=True, nogil=True)(copy)
        for space in spaces:  # calls between kernels go to the compiled ones
            for key, value in space.items():
                if isinstance(value, types.FunctionType) and value in table:
                    space[key] = table[value]
        out = {}
        for mod in mods:
            sigs = mod.signatures(nt)
            for name in mod.KERNELS:
                disp = table[getattr(mod, name)]
                if name in sigs:  # only these types: others raise TypeError, never compile
                    disp.compile(sigs[name])
                    disp.disable_compile()
                out[name] = disp
    finally:
        numba.config.CACHE_DIR = saved
    _compile_seconds = time.perf_counter() - t0
    return types.SimpleNamespace(compiled=True, **out)


if __name__ == "__main__":  # pragma: no cover - compile once, report the time
    k = kernels()
    print(f"compiled={k.compiled} in {compile_seconds()} s", file=sys.stderr)
