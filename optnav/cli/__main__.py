"""``python -m optnav.cli`` = ``optnav``."""

import sys

from optnav.cli import main

sys.exit(main())
