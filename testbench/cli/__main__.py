"""``python -m testbench.cli``: the same as the ``fxbench`` command."""

import sys

from . import main

sys.exit(main())
