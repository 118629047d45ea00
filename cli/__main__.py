"""``python -m cli``: the ``hybrid-planner`` command."""

import sys

from cli.main import main

sys.exit(main())
