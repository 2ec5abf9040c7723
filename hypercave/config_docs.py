"""The configuration keys' tables of docs/configuration.md, written from the keys' declarations.

`docs/make_config_tables.py` writes them (or, with --check, says whether they are current);
`tests/test_config_docs.py` fails when the page and the declarations disagree. Here because it
reads both ends' declarations (server and client), which only `hypercave/` may wire together.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from protocol.config import Key, Section

PAGE = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"
BEGIN = "<!-- config tables: written by docs/make_config_tables.py from the declarations -->"
END = "<!-- end of config tables -->"


def file_tables() -> dict[str, Mapping[str, Sequence[Key]]]:
    """Each kind of file's tables, by table name, as the two readers take them."""
    from client.config import CLIENT_TABLES
    from protocol.motionstar.frames import TRACKER_KEYS
    from server.config import SERVER_TABLES

    server = dict(SERVER_TABLES)
    server["tracker"] = TRACKER_KEYS
    return {"server file (`hypercave serve --config`)": server,
            "viewer file (`hypercave view --config`)": CLIENT_TABLES}


def _value(value: Any) -> str:
    """A default as it would be written in TOML."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else repr(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _default(key: Key) -> str:
    """The default column: what stands when the key is left out."""
    if key.shown:
        return key.shown
    if key.required:
        return "required"
    if key.default is None:
        return "none"
    if isinstance(key.check, Section):
        return ", ".join(f"{k.name} {_value(getattr(key.default, k.target))}"
                         for k in key.check.keys if k.required)
    value = _value(key.default)
    return f"`{value}`" if value else "`\"\"`"


def key_table(keys: Sequence[Key]) -> str:
    """One table's keys as a Markdown table: key, value expected, default, unit, meaning."""
    rows = ["| key | value | default | unit | meaning |", "|---|---|---|---|---|"]
    for key in keys:
        cells = (f"`{key.name}`", key.check.expects, _default(key), key.unit, key.doc)
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


def tables_markdown() -> str:
    """Every file kind's tables, each a heading and a Markdown table, nested tables after."""
    out = []
    for kind, tables in file_tables().items():
        out.append(f"### The {kind}")
        for name, keys in tables.items():
            out += ["", f"`[{name}]`", "", key_table(keys)]
            nested: dict[tuple[Key, ...], list[str]] = {}
            for key in keys:
                if isinstance(key.check, Section):
                    nested.setdefault(key.check.keys, []).append(f"`[{name}.{key.name}]`")
            for section_keys, names in nested.items():
                out += ["", ", ".join(names), "", key_table(section_keys)]
        out.append("")
    return "\n".join(out)


def with_tables(page: str) -> str:
    """`page` with the text between its BEGIN and END markers replaced by the tables."""
    head, begin, rest = page.partition(BEGIN)
    _, end, tail = rest.partition(END)
    if not begin or not end:
        raise ValueError(f"{PAGE.name} lacks the markers {BEGIN!r} and {END!r}")
    return f"{head}{BEGIN}\n\n{tables_markdown()}\n{END}{tail}"
