"""One module per `hypercave` sub-command.

Each module defines `HELP` (one line), optionally `ORDER` (its place in `--help`),
`add_arguments(parser)` and `run(args) -> int`. Modules stay light to import: heavy imports
happen inside `run`, so `hypercave --help` is instant.
"""
