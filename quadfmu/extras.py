"""The optional parts of quadfmu (pyproject.toml's extras) and what a user who lacks one is
told: which extra, and the pip command that installs it for this installation.

    extras.require("sweep", "pandas", "pyarrow", "tqdm", needed_by="quadfmu sweep")
    extras.install_command("viewer")   # pip install -e '.[viewer]' in a checkout

Standard library only (with quadfmu.errors), so that `quadfmu --help` stays fast.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from quadfmu.errors import ExtraMissingError

# What each extra brings that a command imports (pyproject.toml's lists, by import name).
MODULES = {
    "sweep": ("pandas", "pyarrow", "tqdm"),
    "viewer": ("viser", "rerun"),
}
# The top-level folder of a source checkout, which an editable install points at.
CHECKOUT = Path(__file__).resolve().parent.parent


def from_checkout() -> bool:
    """True when quadfmu runs from a source checkout (pip install -e ., or PYTHONPATH),
    False when it was installed from a wheel, which carries its built FMUs."""
    from quadfmu.fmu import installed_dir

    return installed_dir() is None


def install_command(extra: str) -> str:
    """The pip command that adds `extra`: from the checkout's folder for a checkout (as the
    README installs it), from the index for an installed package."""
    if from_checkout():
        where = "." if Path.cwd() == CHECKOUT else str(CHECKOUT)
        return f"pip install -e '{where}[{extra}]'"
    return f"pip install 'quadfmu[{extra}]'"


def missing(extra: str, reason: str, *, needed_by: str) -> ExtraMissingError:
    """The error saying that `needed_by` needs `extra` (for `reason`) and how to install it."""
    return ExtraMissingError(extra, reason, needed_by=needed_by, install=install_command(extra))


def require(extra: str, *modules: str, needed_by: str) -> list[ModuleType]:
    """The modules, imported; ExtraMissingError naming `extra` if one cannot be (missing,
    or broken: any exception its import raises)."""
    out = []
    for name in modules:
        try:
            out.append(importlib.import_module(name))
        except Exception as exc:
            reason = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            raise missing(extra, reason, needed_by=needed_by) from None
    return out
