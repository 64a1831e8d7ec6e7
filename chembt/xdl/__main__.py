"""``python -m chembt.xdl [--import-markdown xdl-steps.md] [--summary]``: maintain the step table (see chembt.xdl.library)."""

import sys

from chembt.xdl.library import main

sys.exit(main())
