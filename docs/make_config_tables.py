"""Write the configuration keys' tables of docs/configuration.md from the keys' declarations.

    .venv/bin/python docs/make_config_tables.py           # rewrite the tables
    .venv/bin/python docs/make_config_tables.py --check   # exit 1 when they are stale

The declarations (`protocol.config.Key`, on the configuration dataclasses' fields and in the
walls' and tracker's key tuples) are the truth; the page's text outside the markers is kept.
"""

from __future__ import annotations

import sys

from hypercave.config_docs import PAGE, with_tables


def main(argv: list[str]) -> int:
    """Rewrite the page's tables, or with --check report whether they are current."""
    page = PAGE.read_text(encoding="utf-8")
    current = with_tables(page)
    if "--check" in argv:
        if current != page:
            print(f"{PAGE} is stale: run python docs/make_config_tables.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(current, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
