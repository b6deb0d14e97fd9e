r"""The numba kernels of :mod:`elastocap.lamellae._meniscus_jit`, compiled ahead of time (AOT).

Why: a process that uses numba's just-in-time kernels pays for numba itself before the first
cell is solved: importing numba, defining its dispatchers and, on the first call, building
its CPU target (loading every lowering registry), even when the machine code comes from
numba's on-disk cache.  For a short run that is most of the start-up
(``benchmarks/bench_meniscus.py --startup`` measures it).  The same kernels compiled once
into an ordinary extension module load in milliseconds and need neither numba nor LLVM.

How: :func:`build` compiles the four drivers (:data:`KERNELS`, with the argument types that
:mod:`elastocap.lamellae.meniscus_jit` passes) with ``numba.pycc`` into
``_meniscus_aot_<key>.<ext>`` in the cache directory (:func:`cache_dir`); ``<key>`` hashes
the kernels' source, this file, and the numba, numpy and Python versions, so a changed
kernel or an upgraded compiler gets a new module and a stale one is never loaded.  The
machine code is the one numba's JIT makes from the same source (same flags: no fastmath,
numpy's error model in every kernel), so the numbers agree bit for bit
(``tests/lamellae/test_meniscus_jit.py`` checks it); it targets the generic CPU of the platform, so a
cache directory shared between machines stays valid.

:func:`kernels` is what :mod:`elastocap.lamellae.meniscus_jit` calls at import: the AOT module when
it is cached or can be built (the first import on a machine builds it, a few seconds, and
logs that it does), else numba's JIT kernels.  A failed build (no C compiler, say) is
recorded in ``<module>.failed`` beside it and not retried; delete that file to retry.

Environment: ``ELASTOCAP_AOT=0`` skips the AOT module (JIT kernels only);
``ELASTOCAP_CACHE_DIR`` chooses the cache directory.

Public API only (issue 12): the build uses ``numba.pycc.CC`` as documented (``export``,
``compile``, ``output_dir``, ``target_cpu``, ``verbose``) and the dispatchers' documented
``py_func``; nothing of pycc's internals is touched.  The price: pycc has no public option to
release the GIL (``nogil``), so the AOT drivers hold it (``meniscus_jit.releases_gil()`` is
False for them and large batches are not split over threads; ``ELASTOCAP_AOT=0`` gives the
JIT kernels, which release it).  ``numba.pycc`` is marked "pending deprecation" by numba, so
``pyproject.toml`` bounds numba above at the last minor version with which this build is
tested (0.68); if pycc goes away or a build fails, :func:`kernels` falls back to the JIT
kernels and only the start-up gets slower (``tests/lamellae/test_meniscus_jit.py`` runs that
fallback in fresh processes).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import logging
import os
import shutil
import sys
import sysconfig
import tempfile
import types
import warnings
from pathlib import Path

from elastocap.lamellae import _meniscus_codes


log = logging.getLogger(__name__)

_A = "f8[::1]"  # contiguous float64 vector, as the wrapper passes every vector
_CELLS = ", ".join([_A] * 12)  # th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, tolv
_PERIODIC = ", ".join([_A] * 9)  # theta, s, c, V, d, alpha, ca, sa, tolv
_SERIES = f"{_A}, {_A}, {_A}"  # g_series, dg_series, guess_poly
_OUT = "f8[:, ::1], i8[::1], i8[::1]"  # out, icase, status

#: exported drivers of elastocap.lamellae._meniscus_jit and their argument types (return: status flags)
KERNELS = {
    "cells_kernel": f"i8({_CELLS}, i8, b1, {_SERIES}, {_OUT})",
    "periodic_kernel": f"i8({_PERIODIC}, i8, b1, {_SERIES}, {_OUT})",
    "cells_derivatives_kernel": f"i8({_CELLS}, i8, b1, f8, {_SERIES}, {_OUT}, f8[:, :, ::1])",
    "periodic_derivatives_kernel": f"i8({_PERIODIC}, i8, b1, f8, {_SERIES}, {_OUT}, f8[:, :, ::1])",
}

_HERE = Path(__file__).resolve().parent
_SOURCES = ("_meniscus_jit.py", "_meniscus_jit_cell.py", "_meniscus_jit_deriv.py", "_meniscus_codes.py",
            "_meniscus_aot.py")
_PREFIX = "_meniscus_aot_"


def enabled() -> bool:
    """False when ``ELASTOCAP_AOT`` is set to ``0`` (or ``false``/``no``/``off``)."""
    return os.environ.get("ELASTOCAP_AOT", "").strip().lower() not in ("0", "false", "no", "off")


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "none"


def key() -> str:
    """Hash of what the compiled module depends on: the kernel sources and the tool versions."""
    import numpy

    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((_HERE / name).read_bytes())
    h.update(f"numba {_version('numba')} numpy {numpy.__version__} {sys.version}".encode())
    return h.hexdigest()[:16]


def module_name() -> str:
    return _PREFIX + key()


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(d, os.W_OK | os.X_OK)


def cache_dir() -> Path:
    """Where the compiled module lives: ``$ELASTOCAP_CACHE_DIR``, else the package's
    ``__pycache__`` (beside numba's cache), else ``$XDG_CACHE_HOME/elastocap`` (or
    ``~/.cache/elastocap``) when the package directory is read-only."""
    env = os.environ.get("ELASTOCAP_CACHE_DIR", "").strip()
    if env:
        return Path(env).expanduser()
    here = _HERE / "__pycache__"
    if _writable(here):
        return here
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "elastocap"


def module_path(directory: Path | None = None) -> Path:
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or importlib.machinery.EXTENSION_SUFFIXES[0]
    return Path(directory or cache_dir()) / (module_name() + suffix)


def _import(path: Path) -> types.ModuleType:
    name = path.name.split(".")[0]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def load(directory: Path | None = None) -> types.ModuleType | None:
    """The compiled module of the current kernels if it is in the cache, else None."""
    path = module_path(directory)
    if not path.exists():
        return None
    try:
        return _import(path)
    except ImportError as err:  # a truncated or foreign file: rebuild it
        log.warning("elastocap: cannot load the compiled meniscus kernels %s (%s); rebuilding", path, err)
        return None


def build(directory: Path | None = None) -> Path:
    """Compile :data:`KERNELS` into the cache (atomically); return the module's path.

    Raises ImportError when numba (or its ``pycc``) is missing, anything else when the
    compilation fails.  Older compiled modules in the same directory are removed.
    """
    directory = Path(directory or cache_dir())
    with warnings.catch_warnings():
        # pycc is "pending deprecation"; kernels() falls back to the JIT if it disappears
        warnings.simplefilter("ignore")
        from numba.pycc import CC
    from elastocap.lamellae import _meniscus_jit as J


    target = module_path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".aot-build-", dir=directory))
    try:
        cc = CC(module_name())
        cc.output_dir = str(tmp)
        cc.target_cpu = "generic"  # portable across the machines that may share this cache
        cc.verbose = False
        for name, sig in KERNELS.items():
            cc.export(name, sig)(getattr(J, name).py_func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        built = tmp / target.name
        if not built.exists():
            raise RuntimeError(f"numba.pycc produced no {target.name} in {tmp}")
        os.replace(built, target)  # atomic: a concurrent build or load sees all or nothing
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for old in directory.glob(_PREFIX + "*"):
        if old.name.split(".")[0] != module_name():
            old.unlink(missing_ok=True)
    return target


def _namespace(mod: types.ModuleType) -> types.SimpleNamespace:
    """The kernels of ``mod`` with the codes of _meniscus_codes (what meniscus_jit reads)."""
    codes = {k: v for k, v in vars(_meniscus_codes).items() if k.isupper()}
    return types.SimpleNamespace(**codes, **{name: getattr(mod, name) for name in KERNELS},
                                 __name__=mod.__name__, __file__=getattr(mod, "__file__", None))


def kernels():
    """``(kernels, backend)``: the AOT module (backend ``"aot"``), built on first use, or
    numba's JIT module :mod:`elastocap.lamellae._meniscus_jit` (``"jit"``).

    Raises ImportError when neither is usable (numba missing and nothing compiled).
    """
    if enabled():
        directory = cache_dir()
        mod = load(directory)
        failed = directory / (module_name() + ".failed")
        if mod is None and not failed.exists():
            try:
                log.info("elastocap: compiling the meniscus kernels ahead of time into %s "
                         "(once per machine and version)", directory)
                mod = _import(build(directory))
            except ImportError:
                mod = None  # numba or pycc missing: nothing to record, the JIT import decides
            except Exception as err:  # noqa: BLE001 (a compiler failure must not stop a run)
                try:  # (the build may have failed before creating the directory)
                    directory.mkdir(parents=True, exist_ok=True)
                    failed.write_text(f"{type(err).__name__}: {err}\n")
                except OSError:
                    pass
                warnings.warn(f"elastocap: the ahead-of-time build of the meniscus kernels failed "
                              f"({type(err).__name__}: {err}); using numba's JIT kernels (slower "
                              f"start-up). Recorded in {failed}; delete it to retry.",
                              RuntimeWarning, stacklevel=3)
        if mod is not None:
            return _namespace(mod), "aot"
    from elastocap.lamellae import _meniscus_jit


    return _meniscus_jit, "jit"
