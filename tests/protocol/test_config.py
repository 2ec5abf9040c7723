"""The configuration mechanism: keys declared once, tables read against them, one-line errors."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from protocol.config import (
    REQUIRED,
    ConfigError,
    FilePath,
    Flag,
    Key,
    Number,
    Section,
    Text,
    Vector,
    declared,
    decode_toml,
    problem,
    read_table,
    setting,
    sub_table,
)

KEYS = (
    Key("count", Number(1, 10, integer=True), 3, "how many"),
    Key("gain", Number(above=0), 1.0, "how loud"),
    Key("colour", Text(("red", "green")), "red", "which", attr="hue"),
    Key("corner", Vector(3), REQUIRED, "where"),
    Key("on", Flag(), False, "whether"),
    Key("notes", FilePath(what="a path"), None, "read from"),
)


def read(table: dict) -> dict:
    return read_table(table, KEYS, "room.toml", "box", folder="/etc/room")


def test_values_are_checked_converted_and_stored_by_attribute():
    got = read({"corner": [0, 1, 2], "colour": "green", "gain": 2, "notes": "n.txt"})
    assert got == {"corner": (0.0, 1.0, 2.0), "hue": "green", "gain": 2.0,
                   "notes": "/etc/room/n.txt"}
    assert isinstance(got["gain"], float)
    assert read({"corner": [0, 0, 0], "notes": "/abs/n.txt"})["notes"] == "/abs/n.txt"


@pytest.mark.parametrize(("table", "message"), [
    ({"corner": [0, 0, 0], "gain": "loud"},
     "room.toml [box] gain: expected a number > 0, got 'loud'"),
    ({"corner": [0, 0, 0], "count": 11},
     "room.toml [box] count: expected an integer in 1..10, got 11"),
    ({"corner": [0, 0, 0], "count": 2.5},
     "room.toml [box] count: expected an integer in 1..10, got 2.5"),
    ({"corner": [0, 0, 0], "on": 1}, "room.toml [box] on: expected true or false, got 1"),
    ({"corner": [0, 0, 0], "colour": "blue"},
     "room.toml [box] colour: expected one of red, green, got 'blue'"),
    ({"corner": [0, True, 0]},
     "room.toml [box] corner: expected a list of 3 numbers, got [0, True, 0]"),
    ({"corner": [0, 0, 0], "colr": "red"},
     "room.toml [box] colr: unknown key; known: count, gain, colour, corner, on, notes"),
    ({}, "room.toml [box] corner: missing; expected a list of 3 numbers (where)"),
    ("box", "room.toml [box]: expected a table, got 'box'"),
])
def test_each_mistake_is_one_line_naming_file_table_and_key(table, message):
    with pytest.raises(ConfigError) as err:
        read(table)
    assert str(err.value) == message
    assert "\n" not in str(err.value)


def test_a_missing_table_is_empty_and_a_table_that_is_not_one_is_refused():
    assert sub_table({}, "box", "room.toml") == {}
    with pytest.raises(ConfigError, match=r"^room.toml \[box\]: expected a table, got 5$"):
        sub_table({"box": 5}, "box", "room.toml")


def test_several_unknown_keys_are_named_together():
    with pytest.raises(ConfigError, match=r"\[box\] a, b: unknown keys; known: count"):
        read({"corner": [0, 0, 0], "b": 1, "a": 2})


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


@dataclass(frozen=True)
class Span:
    low: float = setting(Number(), doc="the low end")
    high: float = setting(Number(), doc="the high end")
    step: float = setting(Number(above=0), 0.5, "the step", unit="m")

    def __post_init__(self) -> None:
        if self.high <= self.low:
            raise ValueError("high must be above low")


@dataclass
class Settings:
    size_mb: int = setting(Number(above=0), 2, "a size", name="size", table="t",
                           store=lambda mb: int(mb * 1024))
    tags: dict = setting(Section((), dict), {}, "free", table="t")
    span: Span = setting(Section(declared(Span), Span), Span(0.0, 1.0), "a span", table="t")
    other: str = setting(Text(), "x", "elsewhere", table="u")


def test_a_dataclass_declares_its_fields_by_their_keys():
    keys = declared(Settings, "t")
    assert [(k.name, k.target) for k in keys] == [("size", "size_mb"), ("tags", "tags"),
                                                  ("span", "span")]
    assert Settings().size_mb == 2048  # the default is stored as the attribute holds it
    assert keys[0].default == 2 and keys[0].doc == "a size"
    assert [k.name for k in declared(Settings, "u")] == ["other"]
    assert [k.required for k in declared(Span)] == [True, True, False]
    got = read_table({"size": 3, "span": {"low": 1, "high": 2}}, keys, "f.toml", "t")
    assert got == {"size_mb": 3072, "span": Span(1.0, 2.0)}


def test_a_nested_table_is_named_with_its_parent_and_its_builder_errors_too():
    keys = declared(Settings, "t")
    with pytest.raises(ConfigError, match=r"^f.toml \[t.span\] high: missing; expected a "
                                          r"number \(the high end\)$"):
        read_table({"span": {"low": 1}}, keys, "f.toml", "t")
    with pytest.raises(ConfigError, match=r"^f.toml \[t.span\]: high must be above low$"):
        read_table({"span": {"low": 1, "high": 0}}, keys, "f.toml", "t")


def test_problem_applies_the_same_checks_to_an_object():
    assert problem(Span(0.0, 1.0), declared(Span)) is None
    assert problem(Span(0.0, 1.0, step=-1.0), declared(Span)) == (
        "step: expected a number > 0, got -1.0")


def test_toml_that_does_not_decode_names_the_file():
    assert decode_toml(b"[a]\nb = 1\n", "f.toml") == {"a": {"b": 1}}
    for raw in (b"[a\n", b"\xff"):
        with pytest.raises(ConfigError, match=r"^f.toml: not valid TOML"):
            decode_toml(raw, "f.toml")
