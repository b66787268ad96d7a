"""``python -m coil.cli``: the ``coil`` command (as the tests and a checkout without the script
run it)."""

import sys

from coil.cli import main

sys.exit(main())
