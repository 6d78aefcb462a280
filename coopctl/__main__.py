"""``python -m coopctl`` is the ``coopctl`` command."""
import sys

from coopctl.cli import main

sys.exit(main())
