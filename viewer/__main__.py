"""`python -m quadfmu.viewer`: the viewer's command line on its own (see its cli)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
