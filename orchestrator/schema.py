"""The structure of scenario and sweep files, declared once and checked before anything else.

A schema says which keys a table may hold and what kind of value each is (a table, a list, text,
a number, a Boolean); ``check`` walks a parsed TOML file against it and raises ``ScenarioError``
naming the file, the key in the file's own notation (``[time] step``, ``[fmus.aero.parameters]``,
``[coupling] connections[2]``) and what was expected. What values mean (ranges, FMU variables,
connections) is resolved afterwards, by the scenario loader.
"""
from __future__ import annotations

from dataclasses import dataclass, field


class ScenarioError(ValueError):
    """A scenario file that cannot run: which file, which key, what was expected."""

    def __init__(self, file, key: str, message: str):
        self.file, self.key, self.message = str(file), printable(key), printable(message)
        super().__init__(f"{file}: {self.key}: {self.message}")


def printable(text: str) -> str:
    """``text`` with control characters escaped (a key "kin\\n" stays on one line of the message)."""
    return "".join(c if c.isprintable() or c == " " else repr(c)[1:-1] for c in str(text))


@dataclass(frozen=True)
class Table:
    """A TOML table: ``fields`` (key -> spec) or, with ``each``, any key whose value has that
    spec (the key must then match ``key_pattern``); ``open`` allows keys not listed."""

    fields: dict = field(default_factory=dict)
    each: object = None
    open: bool = False


@dataclass(frozen=True)
class ListOf:
    item: object


TEXT, NUMBER, INTEGER, BOOLEAN, ANY = "a string", "a number", "an integer", "true or false", "any value"


def _kind_ok(value, kind: str) -> bool:
    if kind == TEXT:
        return isinstance(value, str)
    if kind == BOOLEAN:
        return isinstance(value, bool)
    if kind == INTEGER:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == NUMBER:
        return isinstance(value, int | float) and not isinstance(value, bool)
    return True


def _key(section: str, name: str) -> str:
    """How a key is named in messages: ``[section] name``, or ``name`` at the top."""
    return f"{section} {name}" if section else name


def check(file, value, spec, key: str = "", section: str = "") -> None:
    """Raise ScenarioError where ``value`` does not have the structure ``spec`` declares.
    ``key`` names ``value`` itself; ``section`` is the ``[table]`` its keys belong to."""
    if isinstance(spec, Table):
        if not isinstance(value, dict):
            raise ScenarioError(file, key or "(file)", f"expected a table, got {type(value).__name__} {value!r}")
        for k, v in value.items():
            if k in spec.fields:
                sub = spec.fields[k]
            elif spec.each is not None:
                sub = spec.each
            elif spec.open:
                continue
            else:
                raise ScenarioError(file, _key(section, k),
                                    f"unknown key; expected one of {', '.join(sorted(spec.fields))}")
            name = f"[{section[1:-1]}.{k}]" if section else f"[{k}]"
            if isinstance(sub, Table):
                check(file, v, sub, name, name)
            else:
                check(file, v, sub, _key(section, k), section)
    elif isinstance(spec, ListOf):
        if not isinstance(value, list):
            raise ScenarioError(file, key, f"expected a list, got {value!r}")
        for i, item in enumerate(value):
            check(file, item, spec.item, f"{key}[{i + 1}]", section)
    elif not _kind_ok(value, spec):
        raise ScenarioError(file, key, f"expected {spec}, got {value!r}")


IMPLICIT = Table({"acceleration": TEXT, "relaxation": NUMBER, "max_iterations": INTEGER,
                  "relative_tolerance": NUMBER, "absolute_tolerance": NUMBER, "reuse": INTEGER,
                  "filter": NUMBER, "accelerated": ListOf(TEXT), "on_divergence": TEXT,
                  "predictor": TEXT})

SCENARIO = Table({
    "title": TEXT,
    "description": TEXT,
    "fmus": Table(each=Table({"fmu": ANY, "parameters": Table(open=True), "role": TEXT})),
    "time": Table({"start": NUMBER, "stop": NUMBER, "wingbeats": NUMBER, "step": NUMBER,
                   "steps_per_wingbeat": ANY, "flap_frequency": ANY, "period": NUMBER, "last_step": TEXT, "tolerance": NUMBER,
                   "tolerance_on": ListOf(TEXT), "first_steps_per_wingbeat": INTEGER,
                   "max_steps_per_wingbeat": INTEGER}),
    "coupling": Table({"scheme": TEXT, "connections": ListOf(ANY), "implicit": IMPLICIT}),
    "output": Table({"record": ListOf(TEXT), "harmonics": ListOf(TEXT), "orders": ListOf(INTEGER)}),
})
"""A scenario file; the FMU library adds its own section (e.g. ``[wing]``), checked by the library."""

SWEEP = Table({
    "title": TEXT,
    "description": TEXT,
    "base": TEXT,
    "compare": TEXT,
    "sweep": Table({"mode": TEXT, "samples": INTEGER, "seed": INTEGER, "parameters": Table(open=True)}),
})
"""A sweep file (docs/sweeps.md)."""


def with_section(schema: Table, name: str | None) -> Table:
    """``schema`` that also admits the FMU library's own ``[name]`` table (checked by it)."""
    if not name:
        return schema
    return Table({**schema.fields, name: Table(open=True)}, schema.each, schema.open)
