"""``python -m wamctl`` is the same as the ``wamctl`` console script."""

import sys

from wamctl.cli.main import main

sys.exit(main())
