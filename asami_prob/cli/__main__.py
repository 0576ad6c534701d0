"""``python -m asami_prob.cli``: the ``asami-prob`` command."""

import sys

from .app import main

sys.exit(main())
