"""A package's names imported when first used (PEP 562), written once for quadfmu and
quadfmu_build: here, in the build, because the build never imports quadfmu."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_getattr(package: str, homes: dict[str, tuple[str, str]],
                 namespace: dict) -> Callable[[str], object]:
    """A module ``__getattr__`` for `package`: a name of `homes` (name -> (module, its name
    there)) from its module, else a submodule as an attribute (``package.tables`` after
    ``import package``); either kept in `namespace` (the package's globals), so it is looked
    up once."""

    def lazy_attribute(name: str):
        home = homes.get(name)
        if home is not None:
            value = getattr(importlib.import_module(home[0]), home[1])
        else:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        namespace[name] = value
        return value

    return lazy_attribute
