"""``python -m cli``: the same as the ``fleet`` command."""

import sys

from cli.main import main

sys.exit(main())
