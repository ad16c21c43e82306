"""``python -m frontier4d.cli``: the ``frontier4d`` command."""

import sys

from frontier4d.cli import main

sys.exit(main())
