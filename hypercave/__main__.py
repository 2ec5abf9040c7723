"""`python -m hypercave` runs the command line."""

from hypercave.cli import main

raise SystemExit(main())
