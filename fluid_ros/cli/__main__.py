"""``python -m fluid_ros.cli``: the ``fluid-ros`` command without its console script."""

import sys

from fluid_ros.cli import main

sys.exit(main())
