"""``python -m tricopter``: the ``tricopter`` command."""

import sys

from ._entry import main

sys.exit(main())
