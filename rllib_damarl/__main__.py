"""``python -m rllib_damarl`` is the ``damarl`` command."""

import sys

from rllib_damarl.cli import main

sys.exit(main())
