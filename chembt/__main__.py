import sys

from chembt.cli import main

sys.exit(main())
