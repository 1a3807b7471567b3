"""Reading a spec's YAML as plain values that remember their line.

The text is composed with :func:`yaml.compose` under the safe loader, and each node
becomes a :class:`_Y` (value and line); nothing is constructed but plain scalars, and
any other tag or an alias is refused. :class:`_Reader` reads typed fields from those
values and words every error as ``FILE:LINE: WHERE: problem``.

YAML 1.1 (the safe loader's schema) reads the unquoted words ``yes``/``no``/``on``/``off``
and ``true``/``false`` (in any of the cases ``on``, ``On``, ``ON``) as booleans. Where
the spec expects a string (mapping keys, names, state references, paths, doc text,
guards) such a word is taken as written, so a state may be called ``off`` and a path
``no``; see :meth:`_Y.as_text` and :meth:`_Y.as_guard`.
"""

from __future__ import annotations

import difflib
import keyword
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import yaml

from ..errors import SpecError, SpecFormatError, excerpt


@dataclass
class _Y:
    """A YAML value and its line. ``word`` is the text of an unquoted scalar that YAML 1.1
    read as a boolean (``off``, ``yes``, ``True``, ...), else None."""
    value: Any
    line: int | None
    word: str | None = field(default=None, repr=False)

    def as_text(self) -> Any:
        """The value where a string is expected: a YAML 1.1 boolean becomes the word written."""
        return self.word if self.word is not None else self.value

    def as_guard(self) -> Any:
        """The value where a guard is expected: ``true``/``false`` (any case) stay the boolean
        constants, other YAML 1.1 booleans (``on``, ``no``, ...) are the words written, which
        the guard language reads as names."""
        if self.word is not None and self.word.lower() not in ("true", "false"):
            return self.word
        return self.value


_STD_TAGS = {"tag:yaml.org,2002:" + t for t in ("map", "seq", "str", "int", "float", "bool", "null")}


# C0 controls but tab, newline and carriage return; DEL; C1 controls; lone surrogates (a
# "\ud800" escape in a double-quoted YAML string): none can be written to a UTF-8 output
_NOT_TEXT = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\ud800-\udfff]")


def _to_y(node: yaml.Node, source: str) -> _Y:
    line = node.start_mark.line + 1
    if node.tag not in _STD_TAGS:
        raise SpecFormatError(f"unsupported YAML tag {node.tag!r}: a spec holds plain data only",
                              source=source, line=line)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Y] = {}
        for knode, vnode in node.value:
            key = _to_y(knode, source)
            k = key.as_text()
            if not isinstance(k, str):
                raise SpecFormatError(f"keys must be strings, got {k!r}",
                                      source=source, line=key.line)
            if k in out:
                raise SpecFormatError(f"duplicate key {k!r} (first on line "
                                      f"{out[k].line})", source=source, line=key.line)
            item = _to_y(vnode, source)
            item.key_line = key.line  # type: ignore[attr-defined]
            out[k] = item
        return _Y(out, line)
    if isinstance(node, yaml.SequenceNode):
        return _Y([_to_y(n, source) for n in node.value], line)
    if isinstance(node, yaml.ScalarNode):
        try:
            value = yaml.constructor.SafeConstructor().construct_object(node)
        except ValueError as exc:   # e.g. an integer of more than 4300 digits
            raise SpecFormatError(f"value {excerpt(node.value)} cannot be read ({excerpt(str(exc))})",
                                  source=source, line=line) from None
        if not isinstance(value, str | int | float | bool | type(None)):
            raise SpecFormatError(f"unsupported value {node.value!r} (tag {node.tag})",
                                  source=source, line=line)
        if isinstance(value, str):
            bad = _NOT_TEXT.search(value)
            if bad:
                raise SpecFormatError(f"{excerpt(value)}: character U+{ord(bad.group()):04X} at "
                                      f"{bad.start() + 1} is not text (a control character or a lone "
                                      "surrogate): every output of the spec would carry it",
                                      source=source, line=line)
        plain_bool = isinstance(value, bool) and node.style is None
        return _Y(value, line, node.value if plain_bool else None)
    raise SpecFormatError("aliases and tags are not supported", source=source, line=line)


class DataLoader(yaml.SafeLoader):
    """The safe loader, refusing anchors and aliases as it composes (an alias to a large node
    is a copy of it, and nested aliases grow exponentially: a "billion laughs" document).
    Used for every YAML file the project reads: specs, settings, filter parameters, arrays."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise yaml.composer.ComposerError(
                None, None, "anchors (&name) and aliases (*name) are not supported", event.start_mark)
        return super().compose_node(parent, index)


def load_data(text: str) -> Any:
    """A small YAML document (settings, filter parameters, an array file) as plain Python
    values: composed first by :class:`DataLoader` (anchors and aliases refused, so nothing can
    expand), then read by ``yaml.safe_load``. yaml.YAMLError on bad YAML."""
    yaml.compose(text, Loader=DataLoader)
    return yaml.safe_load(text)


# A spec longer than this is refused before it is parsed (the shipped ones are about 6 kB).
MAX_SPEC_BYTES = 1_000_000


def _read_yaml(text: str, source: str) -> _Y:
    """The whole document as a :class:`_Y`; invalid or empty YAML is a SpecFormatError."""
    if len(text) > MAX_SPEC_BYTES:
        raise SpecFormatError(f"the spec is {len(text):,} characters long; at most {MAX_SPEC_BYTES:,} are "
                              "read (ioi_fsm.spec.yaml_source.MAX_SPEC_BYTES)", source=source)
    try:
        node = yaml.compose(text, Loader=DataLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise SpecFormatError(f"not valid YAML: {getattr(exc, 'problem', exc)}",
                              source=source, line=line) from None
    if node is None:
        raise SpecFormatError("the spec is empty", source=source, line=1)
    return _to_y(node, source)


class _Reader:
    """Typed access to the fields of one spec, raising errors that name the file and line."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, cls: type[SpecError], problem: str, line: int | None, where: str = "") -> SpecError:
        return cls(problem, source=self.source, line=line, where=where)

    def mapping(self, y: _Y, what: str, where: str = "") -> dict[str, _Y]:
        if y.value is None:
            return {}
        if not isinstance(y.value, dict):
            raise self.fail(SpecFormatError, f"{what} must be a mapping", y.line, where)
        return y.value

    def keys(self, m: dict[str, _Y], allowed: Iterable[str], where: str) -> None:
        allowed = tuple(allowed)
        for k, v in m.items():
            if k not in allowed:
                hint = difflib.get_close_matches(k, allowed, n=1)
                more = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(allowed)}"
                raise self.fail(SpecFormatError, f"unknown key {k!r}{more}",
                                getattr(v, "key_line", v.line), where)

    def get(self, m: dict[str, _Y], key: str, kind: type | tuple[type, ...], where: str,
            line: int | None, default: Any = ..., ) -> Any:
        if key not in m or m[key].value is None and default is not ...:
            if default is ...:
                raise self.fail(SpecFormatError, f"missing required key {key!r}", line, where)
            return default
        y = m[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        v = y.as_text() if str in kinds and bool not in kinds else y.value
        ok = isinstance(v, kinds) and not (isinstance(v, bool) and bool not in kinds)
        if not ok:
            names = " or ".join(k.__name__ for k in kinds)
            got = (f"{y.word} (YAML reads it as {str(v).lower()})" if y.word is not None
                   and isinstance(v, bool) else repr(v))
            raise self.fail(SpecFormatError, f"{key!r} must be {names}, got {got}", y.line, where)
        return v

    def name(self, n: str, line: int | None, where: str) -> str:
        if not n.isidentifier() or keyword.iskeyword(n) or n in ("true", "false"):
            raise self.fail(SpecFormatError, f"{n!r} is not a valid name (use letters, digits, _)",
                            line, where)
        return n
