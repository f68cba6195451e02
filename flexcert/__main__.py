"""``python -m flexcert``: the ``flexcert`` command line."""

import sys

from flexcert.reports.cli import main

sys.exit(main())
