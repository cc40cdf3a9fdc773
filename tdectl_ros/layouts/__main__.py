"""``python -m tdectl_ros.layouts``: write the Foxglove and PlotJuggler layouts."""

import sys

from . import main

sys.exit(main())
