"""Lazy public names for a subpackage: ``name -> submodule``, imported on first use (PEP 562)."""

from __future__ import annotations

import importlib


def lazy_names(package: str, public: dict[str, tuple[str, ...]]):
    """``(__getattr__, __dir__, __all__)`` for ``package`` whose submodule ``mod`` holds ``public[mod]``."""
    where = {name: mod for mod, names in public.items() for name in names}
    names = sorted(where)

    def __getattr__(name: str):
        if name in where:
            return getattr(importlib.import_module(f"{package}.{where[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(importlib.import_module(package).__dict__) | set(names))

    return __getattr__, __dir__, names
