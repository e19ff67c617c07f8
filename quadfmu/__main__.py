"""`python -m quadfmu`: the same as the `quadfmu` command."""

import sys

from quadfmu.cli import main

sys.exit(main())
