"""``python -m rma`` (and ``torchrun -m rma``) is the ``rma`` console script."""

import sys

from rma.cli import main

sys.exit(main())
