"""``python -m maglev_gym.cli``: the same as ``maglev-bench``."""

import sys

from maglev_gym.cli.main import main

sys.exit(main())
