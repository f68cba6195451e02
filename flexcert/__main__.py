"""``python -m flexcert``: the ``flexcert`` command line."""

from flexcert.reports.cli import console_main

console_main()
