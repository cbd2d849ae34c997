"""``python -m uavbench``."""

import sys

from .cli import main

sys.exit(main())
