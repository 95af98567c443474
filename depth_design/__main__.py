"""``python -m depth_design`` is the ``depth-design`` command."""

import sys

from .cli import main

sys.exit(main())
