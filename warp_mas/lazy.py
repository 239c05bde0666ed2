"""Names a package imports on first use (PEP 562 module ``__getattr__``), so that importing the
package stays cheap: ``warp_mas`` and ``warp_mas.io`` import Warp, OpenEXR or Pillow only when
one of their names that needs it is first used."""

from __future__ import annotations

import importlib


def lazy_names(package: str, names: dict[str, tuple[str, str]]):
    """``(__getattr__, __dir__)`` for ``package``, resolving ``names`` (name -> (submodule
    relative to the package, attribute)) on first use and caching them in the package."""

    def __getattr__(name):
        if name in names:
            module, attr = names[name]
            value = getattr(importlib.import_module(f".{module}", package), attr)
            vars(importlib.import_module(package))[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(importlib.import_module(package))) | set(names))

    return __getattr__, __dir__
