"""Configuration files: every key declared once, and tables read and checked from the declarations.

A `Key` says what one key of a TOML table is: its name, its check (the type, the range or the
choices, which also say in words what is expected), its default, a one-line meaning and a unit.
A dataclass field can carry its key (`setting`), so the field's default is the key's default;
a table with no dataclass of its own (the walls) is a tuple of keys. `read_table` checks a
decoded table against keys and returns the values by attribute; every error is one line that
names the file, the table and the key, and says what was expected and what was found. The
server (`server/config.py`), the viewer (`client/config.py`) and the documentation's tables
(`hypercave/config_docs.py`) all read the same declarations.

Why in `protocol/`: configuration files are a format that both ends read (one file may describe
an installation for the server and the viewers, and both read its `[walls.NAME]` tables), and
`client/` may not import `server/`. Like the wire formats it is sans-I/O: decoded TOML in,
checked values out; opening the file is left to each end.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import PurePath
from typing import Any


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the file, table and key."""


class _Required:
    """The default of a key that must be given."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a key that must be given.
REQUIRED: Any = _Required()
_KEY = "hypercave.config.key"  # the dataclass field metadata entry that holds a field's Key


class Check:
    """What a key's value must be: `convert` returns the value to store or raises ValueError
    (with a reason, or empty: then the message says `expects` and the value found)."""

    expects = "a value"

    def convert(self, value: Any) -> Any:
        """The value to store for `value`, or ValueError."""
        return value


def _is_number(value: Any, integer: bool = False) -> bool:
    """Whether `value` is a finite number (an int when `integer`; booleans are not numbers)."""
    kinds = int if integer else int | float
    return (isinstance(value, kinds) and not isinstance(value, bool)
            and math.isfinite(value))


def _bounds(lo: float, hi: float, above: float | None) -> str:
    """The range of a number in words: ' > 0', ' >= 1', ' in 0..64' or ''."""
    if above is not None:
        return f" > {above:g}"
    if hi < math.inf:
        return f" in {lo:g}..{hi:g}"
    return f" >= {lo:g}" if lo > -math.inf else ""


@dataclass(frozen=True)
class Number(Check):
    """A finite number (an integer when `integer`) in lo..hi, or strictly above `above`."""

    lo: float = -math.inf
    hi: float = math.inf
    above: float | None = None
    integer: bool = False

    @property
    def expects(self) -> str:  # type: ignore[override]
        """The number wanted, in words."""
        kind = "an integer" if self.integer else "a number"
        return kind + _bounds(self.lo, self.hi, self.above)

    def convert(self, value: Any) -> Any:
        """The number as an int or a float; ValueError outside the range."""
        if (not _is_number(value, self.integer) or not self.lo <= value <= self.hi
                or (self.above is not None and not value > self.above)):
            raise ValueError
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Flag(Check):
    """true or false."""

    expects = "true or false"

    def convert(self, value: Any) -> Any:
        """The boolean; ValueError for anything else (1 is not true here)."""
        if not isinstance(value, bool):
            raise ValueError
        return value


@dataclass(frozen=True)
class Text(Check):
    """A string, one of `choices` when given; `what` names it in words (a path, an address)."""

    choices: tuple[str, ...] = ()
    what: str = ""
    nonempty: bool = False

    @property
    def expects(self) -> str:  # type: ignore[override]
        """The string wanted, in words."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        return self.what or ("a non-empty string" if self.nonempty else "a string")

    def convert(self, value: Any) -> Any:
        """The string; ValueError when it is not one, is empty or is not a choice."""
        if (not isinstance(value, str) or (self.nonempty and not value)
                or (self.choices and value not in self.choices)):
            raise ValueError
        return value


@dataclass(frozen=True)
class FilePath(Text):
    """A file or folder's path; a relative one is taken from the configuration file's folder."""

    nonempty: bool = True


@dataclass(frozen=True)
class Vector(Check):
    """A list of `n` finite numbers (integers when `integer`), each >= lo; not all 0 when
    `nonzero` (a direction). Stored as a tuple."""

    n: int
    lo: float = -math.inf
    integer: bool = False
    nonzero: bool = False

    @property
    def expects(self) -> str:  # type: ignore[override]
        """The list wanted, in words."""
        what = f"a list of {self.n} {'integers' if self.integer else 'numbers'}"
        return what + _bounds(self.lo, math.inf, None) + (", not all 0" if self.nonzero else "")

    def convert(self, value: Any) -> Any:
        """The numbers as a tuple; ValueError for a wrong length, type or range."""
        if (not isinstance(value, list | tuple) or len(value) != self.n
                or not all(_is_number(x, self.integer) and x >= self.lo for x in value)
                or (self.nonzero and math.hypot(*value) < 1e-9)):
            raise ValueError
        return tuple(int(x) if self.integer else float(x) for x in value)


@dataclass(frozen=True)
class Strings(Check):
    """A list of non-empty strings."""

    expects = "a list of strings"

    def convert(self, value: Any) -> Any:
        """The strings as a tuple; ValueError for anything else."""
        if not isinstance(value, list | tuple) or not all(isinstance(s, str) and s for s in value):
            raise ValueError
        return tuple(value)


@dataclass(frozen=True)
class FreeTable(Check):
    """A table whose keys the reader does not check (passed on as a dict)."""

    expects = "a table"

    def convert(self, value: Any) -> Any:
        """A copy of the table; ValueError when it is not one."""
        if not isinstance(value, dict):
            raise ValueError
        return dict(value)


@dataclass(frozen=True)
class Rule(Check):
    """A check given as a function: it returns the value to store, or raises ValueError (its
    message, when it has one, is the error's reason; empty: `expects` is said)."""

    expects: str = "a value"
    rule: Callable[[Any], Any] = Check.convert

    def convert(self, value: Any) -> Any:
        """What the rule makes of `value`."""
        return self.rule(value)


@dataclass(frozen=True)
class Section(Check):
    """A nested table ([table.key]) read against `keys`, then built into a value by `build`
    (whose ValueError is reported against the nested table)."""

    keys: tuple[Key, ...]
    build: Callable[..., Any] = dict

    expects = "a table"


@dataclass(frozen=True)
class Key:
    """One configuration key: its name in the file, check, default, meaning and unit.

    `attr` is the attribute the value fills (the name when empty); `store` turns the checked
    value into the attribute's (a unit: MiB to bytes); `table` says which table a dataclass
    field's key belongs to; `shown` replaces the default in the documentation where the
    default comes from elsewhere (the room's walls).
    """

    name: str
    check: Check
    default: Any = REQUIRED
    doc: str = ""
    unit: str = ""
    attr: str = ""
    store: Callable[[Any], Any] | None = None
    table: str = ""
    shown: str = ""

    @property
    def target(self) -> str:
        """The attribute this key fills."""
        return self.attr or self.name

    @property
    def required(self) -> bool:
        """Whether the key must be given."""
        return self.default is REQUIRED


def setting(check: Check, default: Any = REQUIRED, doc: str = "", *, name: str = "",
            table: str = "", unit: str = "", store: Callable[[Any], Any] | None = None,
            shown: str = "") -> Any:
    """A dataclass field declared by its configuration key (`name`: the field's own name when
    empty); the field's default is the key's default, converted by `store`."""
    key = Key(name, check, default, doc, unit, store=store, table=table, shown=shown)
    metadata = {_KEY: key}
    if default is REQUIRED:
        return field(metadata=metadata)
    value = store(default) if store is not None else default
    if isinstance(value, dict | list):
        return field(default_factory=lambda: type(value)(value), metadata=metadata)
    return field(default=value, metadata=metadata)


def declared(cls: type, table: str | None = None) -> tuple[Key, ...]:
    """The keys a dataclass declares on its fields (those of `table` when given), each with
    the field's name as its attribute and the field's name as its key when it has none."""
    keys = []
    for f in fields(cls):
        key = f.metadata.get(_KEY)
        if key is not None and (table is None or key.table == table):
            keys.append(Key(key.name or f.name, key.check, key.default, key.doc, key.unit,
                            f.name, key.store, key.table, key.shown))
    return tuple(keys)


def where(source: str, table: str, key: str = "") -> str:
    """How an error names a place: 'FILE [TABLE] KEY' (or 'FILE [TABLE]')."""
    return f"{source} [{table}] {key}" if key else f"{source} [{table}]"


def check_known(table: Mapping[str, Any], known: Sequence[str], place: str) -> None:
    """ConfigError when `table` has keys outside `known`, naming them and the known ones."""
    unknown = sorted(set(table) - set(known))
    if unknown:
        noun = "unknown key" if len(unknown) == 1 else "unknown keys"
        raise ConfigError(f"{place} {', '.join(unknown)}: {noun}; known: {', '.join(known)}")


def sub_table(data: Mapping[str, Any], name: str, source: str) -> dict[str, Any]:
    """Table `name` of a document ({} when absent); ConfigError when it is not a table."""
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{where(source, name)}: expected a table, got {table!r}")
    return table


def read_table(table: Any, keys: Sequence[Key], source: str, name: str,
               folder: str | PurePath | None = None) -> dict[str, Any]:
    """The values of the keys `table` gives, checked and stored, by attribute (absent keys are
    left out: the caller's defaults stand). ConfigError for a table that is not one, an unknown
    key, a missing required key or a value its check refuses. `folder`: where relative
    FilePath values are taken from."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where(source, name)}: expected a table, got {table!r}")
    check_known(table, [k.name for k in keys], where(source, name))
    values: dict[str, Any] = {}
    for key in keys:
        place = where(source, name, key.name)
        if key.name not in table:
            if key.required:
                meaning = f" ({key.doc})" if key.doc else ""
                raise ConfigError(f"{place}: missing; expected {key.check.expects}{meaning}")
            continue
        value = table[key.name]
        if isinstance(key.check, Section):
            values[key.target] = read_section(value, key.check, source, f"{name}.{key.name}")
            continue
        try:
            stored = key.check.convert(value)
        except ValueError as exc:
            reason = str(exc)
            raise ConfigError(f"{place}: {reason}" if reason else
                              f"{place}: expected {key.check.expects}, got {value!r}") from None
        if isinstance(key.check, FilePath) and folder is not None:
            stored = str(PurePath(folder) / stored)
        values[key.target] = key.store(stored) if key.store is not None else stored
    return values


def read_section(value: Any, section: Section, source: str, name: str) -> Any:
    """Table `name` read against a section's keys and built; the builder's ValueError is
    reported as a ConfigError naming the table."""
    values = read_table(value, section.keys, source, name)
    try:
        return section.build(**values)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"{where(source, name)}: {exc}") from None


def problem(obj: Any, keys: Sequence[Key]) -> str | None:
    """The first declared check that an object's attributes fail, as 'ATTR: expected ..., got
    ...' (None when all pass; None is accepted where it is the default): a constructor's
    check of the same rules a file is read by."""
    for key in keys:
        value = getattr(obj, key.target)
        if key.store is not None or isinstance(key.check, Section) or (
                value is None and key.default is None):
            continue
        try:
            key.check.convert(value)
        except ValueError as exc:
            reason = str(exc) or f"expected {key.check.expects}, got {value!r}"
            return f"{key.target}: {reason}"
    return None


def decode_toml(raw: bytes, source: str) -> dict[str, Any]:
    """A configuration file's bytes as a TOML document; ConfigError naming the file."""
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None


#: The stereo modes a viewer (and each of its walls) may be set to.
STEREO_MODES = ("mono", "left", "right", "side-by-side", "top-bottom", "anaglyph", "quad-buffer")

#: A `[walls.NAME]` table, which the server (for the room) and the viewers (for their screens)
#: both read: three corners in room metres as seen from inside, the pixels, and the viewer's
#: per-wall overrides.
WALL_KEYS = (
    Key("lower_left", Vector(3), doc="the wall's lower-left corner, seen from inside", unit="m"),
    Key("lower_right", Vector(3), doc="its lower-right corner", unit="m"),
    Key("upper_left", Vector(3), doc="its upper-left corner", unit="m"),
    Key("size", Vector(2, lo=16, integer=True), None, "its pixels, width and height",
        unit="px", shown="[client] size, else [1280, 720]"),
    Key("monitor", Number(0, 64, integer=True), None, "the viewer's monitor for this wall",
        shown="[client] monitor"),
    Key("fullscreen", Flag(), None, "the viewer's window fills the monitor",
        shown="[client] fullscreen"),
    Key("stereo", Text(STEREO_MODES), None, "the viewer's stereo mode for this wall",
        shown="[client] stereo"),
)
