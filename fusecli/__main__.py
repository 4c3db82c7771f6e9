"""``python -m fusecli`` runs the fuse command line."""

from fusecli.cli import main

main()
