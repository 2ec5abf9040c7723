"""docs/configuration.md's tables are the keys' declarations, every key of every table."""

from __future__ import annotations

from hypercave.config_docs import PAGE, file_tables, with_tables


def test_the_pages_tables_are_written_from_the_declarations():
    page = PAGE.read_text(encoding="utf-8")
    assert with_tables(page) == page, "stale: run python docs/make_config_tables.py"


def test_every_declared_key_has_a_row_and_a_meaning():
    page = PAGE.read_text(encoding="utf-8")
    for tables in file_tables().values():
        for name, keys in tables.items():
            assert f"`[{name}]`" in page
            for key in keys:
                assert key.doc, (name, key.name)
                assert f"| `{key.name}` | {key.check.expects} |" in page, (name, key.name)
