"""``python -m dempref`` runs the ``dempref`` command."""

import sys

from dempref.cli import main

sys.exit(main())
