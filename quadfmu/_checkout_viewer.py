"""quadfmu.viewer in a plain source checkout: the top-level folder viewer/ beside quadfmu/.

pyproject.toml installs the folder viewer/ as the package quadfmu.viewer (its
[tool.setuptools] package-dir), so that no package of a generic name goes into
site-packages: a wheel carries it as quadfmu/viewer/, and an editable install maps it with
setuptools' finder. A checkout run without installing it (PYTHONPATH, or the current folder)
has nothing that maps it; this finder does. It answers for quadfmu.viewer alone, with the
viewer/ beside the quadfmu that was imported, and only when that quadfmu is a checkout's
(beside it a pyproject.toml of the project quadfmu; an installed quadfmu carries its viewer
inside). It is asked first, so that a checkout's quadfmu never pairs with the viewer of
another checkout that an editable install maps.

Standard library only: `import quadfmu` installs it.
"""

from __future__ import annotations

import sys
import tomllib
from importlib.machinery import ModuleSpec
from importlib.util import spec_from_file_location
from pathlib import Path

NAME = "quadfmu.viewer"
CHECKOUT = Path(__file__).resolve().parent.parent
FOLDER = CHECKOUT / "viewer"


class CheckoutViewerFinder:
    """A meta path finder for quadfmu.viewer in a checkout; None for any other name."""

    @staticmethod
    def find_spec(fullname: str, path=None, target=None) -> ModuleSpec | None:
        init = FOLDER / "__init__.py"
        if fullname != NAME or not init.is_file() or not _is_checkout():
            return None
        return spec_from_file_location(NAME, init, submodule_search_locations=[str(FOLDER)])


def _is_checkout() -> bool:
    """True when quadfmu/ sits in quadfmu's source tree (not in site-packages, where its
    viewer/ would be another project's)."""
    if (CHECKOUT / "quadfmu" / "viewer").exists():  # installed: the viewer is inside
        return False
    try:
        project = tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]
    except (OSError, ValueError, KeyError):
        return False
    return project.get("name") == "quadfmu"


def install() -> None:
    """Puts the finder first on sys.meta_path, once."""
    if CheckoutViewerFinder not in sys.meta_path:
        sys.meta_path.insert(0, CheckoutViewerFinder)
