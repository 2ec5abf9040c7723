"""The `--announce` option of `simulate` and `serve` (not a sub-command): one JSON line on
stdout per event (listening, stopped), for a process that supervises them (`hypercave demo`)."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

HELP = ("print a JSON line on stdout as it listens ({\"event\": \"listening\", ...}) and as it "
        "stops, for a supervising process such as `hypercave demo`")


def add_announce_argument(parser: argparse.ArgumentParser) -> None:
    """Register --announce."""
    parser.add_argument("--announce", action="store_true", help=HELP)


def announce(event: str, **fields: Any) -> None:
    """One event line: {"event": EVENT, "pid": this process, **fields}, flushed at once."""
    print(json.dumps({"event": event, "pid": os.getpid(), **fields}), flush=True)
