"""``python -m tocopt.cli``: the ``tocopt`` command without its console script."""

import sys

from tocopt.cli import main

sys.exit(main())
