"""`python -m hypercave.demo.child COMMAND ...`: a `hypercave` command (simulate, serve) run as
a child of the demo, which ends when the demo ends (see `processes.die_with_parent`)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Ask to end with the demo, then run the command line as `hypercave` does."""
    from hypercave.demo.processes import die_with_parent

    die_with_parent()
    from hypercave.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
