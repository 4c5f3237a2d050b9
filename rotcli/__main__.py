"""``python -m rotcli`` entry point."""

from rotcli.cli import main

raise SystemExit(main())
