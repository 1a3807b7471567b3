"""Settings files (``--settings FILE``): the perception settings and the spec parameters for
one robot's sensors, in one YAML file, so that they travel with the data they suit::

    format: ioi-settings
    version: 1
    perception:          # PerceptionConfig fields (docs/perception.md)
      metric: cosine
      s_on: 0.2
    spec:                # spec parameters (the spec's `parameters:`)
      delta_t1: 2.5
    node:                # a robot node's options (ioi ros1; docs/ros.md)
      robot_frame: base_footprint

Every section is optional. The ``node`` section's values are kept as written, with their
lines, for the runtime that reads them to check (perception knows no node options). On the
command line, ``--set`` and ``--param`` given beside ``--settings`` override the file's
values. A bad file is a SettingError naming the file, the line and the key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..errors import SettingError
from .config import WORDS, PerceptionConfig

__all__ = ["Settings", "FORMAT", "VERSION", "PRESETS"]

FORMAT, VERSION = "ioi-settings", 1


@dataclass(frozen=True)
class Settings:
    """Perception settings and spec parameters (``spec_params``: name -> value)."""
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    spec_params: dict[str, float] = field(default_factory=dict)
    source: str | None = None
    node: dict[str, tuple[str, int]] = field(default_factory=dict)   # name -> (text, line)
    param_lines: dict[str, int] = field(default_factory=dict)       # spec parameter -> its line

    @classmethod
    def load(cls, path: str | Path, *, base: Settings | None = None) -> Settings:
        """Read a settings file (see the module's text); its values go over ``base`` (a preset)
        when given, else over the defaults."""
        import yaml

        from ioi_fsm.spec.yaml_source import DataLoader
        where = str(path)
        from ..errors import read_small_text
        text = read_small_text(where, limit=1 << 20, error=SettingError, what="settings file")
        try:
            root = yaml.compose(text, Loader=DataLoader)
        except OSError as exc:
            raise SettingError(f"cannot read: {exc.strerror or exc}", source=where) from None
        except UnicodeDecodeError:
            raise SettingError("not UTF-8 text", source=where) from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            raise SettingError(f"not valid YAML: {' '.join(str(getattr(exc, 'problem', exc)).split())}",
                               source=where, line=None if mark is None else mark.line + 1) from None
        top = _mapping(root, where, "the file")
        for key in top:
            if key not in ("format", "version", "perception", "spec", "node"):
                raise SettingError("unknown key; a settings file has format, version, perception, spec, node",
                                   source=where, line=top[key][1], field=key)
        fmt, fline = top.get("format", (None, 1))
        ver, vline = top.get("version", (None, 1))
        if _scalar(fmt) != FORMAT or _scalar(ver) != str(VERSION):
            raise SettingError(f"the file must begin with format: {FORMAT} and version: {VERSION}",
                               source=where, line=fline if _scalar(fmt) != FORMAT else vline)
        values: dict[str, str] = {}
        known = {f.name for f in fields(PerceptionConfig)}
        if "perception" in top:
            for name, (node, line) in _mapping(top["perception"][0], where, "perception").items():
                if name not in known:
                    raise SettingError(f"unknown perception setting; known: {', '.join(sorted(known))}",
                                       source=where, line=line, field=f"perception.{name}")
                values[name] = _scalar(node, where, line, f"perception.{name}")
                if name not in WORDS and _text_number(node, text):
                    raise SettingError(f"a number is written plain (no quotes, block or tag), got "
                                       f"{node.value!r} as a text", source=where, line=line,
                                       field=f"perception.{name}")
        params: dict[str, float] = {}
        lines: dict[str, int] = {}
        if "spec" in top:
            for name, (node, line) in _mapping(top["spec"][0], where, "spec").items():
                text_value = _scalar(node, where, line, f"spec.{name}")
                try:
                    number = float(text_value)
                except ValueError:
                    number = math.nan
                as_text = _text_number(node, text)
                if not math.isfinite(number) or as_text:
                    got = f"{text_value!r} as a text" if as_text else repr(text_value)
                    raise SettingError(f"a spec parameter is a finite number, written plain (no quotes, "
                                       f"block or tag); got {got}", source=where, line=line,
                                       field=f"spec.{name}")
                params[name] = number
                lines[name] = line
        node = dict(base.node) if base is not None else {}
        if "node" in top:
            for name, (n, line) in _mapping(top["node"][0], where, "node").items():
                node[name] = (_scalar(n, where, line, f"node.{name}"), line)
        try:
            config = (base.perception if base is not None else PerceptionConfig()).with_values(values)
        except SettingError as exc:
            at = _line_of(top["perception"][0], exc.field) if "perception" in top else None
            raise SettingError(exc.problem, source=where, line=at,
                               field=f"perception.{exc.field}") from None
        return cls(config, {**(base.spec_params if base is not None else {}), **params}, where, node, lines)

    def to_text(self, *, comment: str = "", full: bool = False) -> str:
        """The settings as a settings file: every perception setting that differs from the
        defaults (``full``: every one that is set, so that the file means the same under any
        preset), and every spec parameter (``comment``: lines put first, after '# ')."""
        default = PerceptionConfig()
        lines = [f"# {c}" for c in comment.splitlines()] + [f"format: {FORMAT}", f"version: {VERSION}"]
        # a None is written (as off) where the default is not None (f_lead_on): a file without
        # it would mean the default; where the default is None (delta_l_deg) it is the default
        changed = [(f.name, getattr(self.perception, f.name)) for f in fields(PerceptionConfig)
                   if (getattr(self.perception, f.name) is not None or getattr(default, f.name) is not None)
                   and (full or getattr(self.perception, f.name) != getattr(default, f.name))]
        if changed:
            lines.append("perception:")
            lines += [f"  {name}: {'off' if value is None else _text(value)}" for name, value in changed]
        if self.spec_params:
            lines.append("spec:")
            lines += [f"  {name}: {_text(value)}" for name, value in self.spec_params.items()]
        if self.node:
            lines.append("node:")
            lines += [f"  {name}: {json.dumps(text)}" for name, (text, _line) in self.node.items()]
        return "\n".join(lines) + "\n"

    def with_values(self, perception: Mapping[str, str] | None = None,
                    spec_params: Mapping[str, float] | None = None) -> Settings:
        """A copy with some values overridden (as ``--set`` and ``--param`` do)."""
        return Settings(self.perception.with_values(perception or {}),
                        {**self.spec_params, **(spec_params or {})}, self.source, self.node,
                        {k: v for k, v in self.param_lines.items() if k not in (spec_params or {})})


def _text(value: Any) -> str:
    """A value as the file writes it: numbers in their shortest exact form, names as is."""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _mapping(node: Any, where: str, what: str) -> dict[str, tuple[Any, int]]:
    """The keys of a YAML mapping node -> (value node, line)."""
    import yaml

    if node is None:
        return {}
    if not isinstance(node, yaml.MappingNode):
        raise SettingError(f"{what} must be a mapping of names to values", source=where,
                           line=node.start_mark.line + 1)
    out: dict[str, tuple[Any, int]] = {}
    for key, value in node.value:
        if not isinstance(key, yaml.ScalarNode):
            raise SettingError("keys are names", source=where, line=key.start_mark.line + 1)
        if key.value in out:
            raise SettingError("a key given twice", source=where, line=key.start_mark.line + 1,
                               field=key.value if what == "the file" else f"{what}.{key.value}")
        out[key.value] = (value, key.start_mark.line + 1)
    return out


def _scalar(node: Any, where: str = "", line: int | None = None, name: str = "") -> str:
    """A scalar's text as written (YAML's own typing is not applied: the settings parse it)."""
    import yaml

    if node is None:
        return ""
    if not isinstance(node, yaml.ScalarNode):
        raise SettingError("a single value is expected", source=where, line=line, field=name)
    return str(node.value)


def _text_number(node: Any, text: str) -> bool:
    """A number written as YAML's text: quoted (``"3"``), a block scalar (``|`` or ``>``) or with
    an explicit tag (``!!str 3``). Refused as the spec's loader refuses it; a name, quoted or
    not, is text either way (the callers skip the settings that take names)."""
    explicit = text[node.start_mark.index:node.start_mark.index + 1] == "!"
    if getattr(node, "style", None) is None and not explicit:
        return False            # plain: read as the setting reads it
    try:
        float(str(node.value).strip())
    except ValueError:
        return False
    return True


def _line_of(node: Any, name: str | None) -> int | None:
    for key, _value in getattr(node, "value", ()):
        if key.value == name:
            return int(key.start_mark.line) + 1
    return None


# ``--preset NAME``: named starting points under a settings file and --set/--param. Spec
# parameters of a preset apply to a spec that declares them.
PRESETS: dict[str, Settings] = {
    "paper": Settings(PerceptionConfig.paper(), {"delta_v": 0.0, "delta_away": 3.0, "delta_close": 0.0},
                      "preset paper"),
    "default": Settings(PerceptionConfig(), {}, "preset default"),
}
