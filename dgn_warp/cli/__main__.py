"""``python -m dgn_warp.cli``."""

import sys

from dgn_warp.cli import main

sys.exit(main())
