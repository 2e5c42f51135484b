"""`python -m activerl.cli COMMAND ...`: the console script without its entry point."""

import sys

from activerl.cli import main

sys.exit(main())
