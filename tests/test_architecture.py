"""The layering of docs/architecture.md, checked against the code: what each perception
folder imports, that the core loads nothing of perception, and that every ``__all__`` is true."""

from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

PERCEPTION = ROOT / "perception"


def allowed_imports() -> dict[str, set[str]]:
    """The table "What each folder may import" of docs/architecture.md."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## What each folder may import", 1)[1].split("\n## ", 1)[0]
    table: dict[str, set[str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`"):
            table[cells[0].strip("`")] = {x.strip() for x in cells[2].split(",") if x.strip()}
    return table


def unit_of(parts: list[str]) -> str:
    """The folder (or top-level module) a module path below perception/ belongs to."""
    return parts[0]


def imports_of(path: Path) -> set[str]:
    """The perception units and 'core' that a module imports."""
    rel = list(path.relative_to(PERCEPTION).with_suffix("").parts)
    package = rel[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
            target = base + (node.module.split(".") if node.module else [])
            if not target:  # "from . import x" at the top of perception
                target = [a.name for a in node.names][:1]
            found.add(unit_of(target))
        else:
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for name in names:
                if name.startswith("ioi_fsm.perception."):
                    found.add(name.split(".")[2])
                elif name == "ioi_fsm" or name.startswith("ioi_fsm."):
                    found.add("core")
    return found


def test_every_folder_imports_only_what_the_architecture_allows() -> None:
    table = allowed_imports()
    units = {p.stem if p.is_file() else p.name for p in PERCEPTION.iterdir()
             if (p.is_dir() and (p / "__init__.py").exists()) or (p.suffix == ".py" and p.stem != "__init__")}
    assert units == set(table), "docs/architecture.md lists every folder and top-level module"
    bad = []
    for path in sorted(PERCEPTION.rglob("*.py")):
        rel = path.relative_to(PERCEPTION)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue
        unit = unit_of(list(rel.with_suffix("").parts))
        for used in imports_of(path) - {unit} - table[unit]:
            bad.append(f"{rel} imports {used}")
    assert not bad, "imports against docs/architecture.md:\n" + "\n".join(bad)


CORE_ONLY = """
import sys
import ioi_fsm, ioi_fsm.cli, ioi_fsm.verify, ioi_fsm.diagram, ioi_fsm.scxml, ioi_fsm.demo
core = sorted(m for m in sys.modules if m.startswith(("ioi_fsm.perception", "ioi_fsm.adapters")))
heavy = sorted(m for m in ("numpy", "msgspec", "matplotlib", "transitions") if m in sys.modules)
ioi_fsm.cli.build_parser()  # registers the perception commands, which load nothing heavy
parser = sorted(m for m in sys.modules if m.startswith("ioi_fsm.perception")
                and not m.startswith("ioi_fsm.perception.commands"))
heavy2 = sorted(m for m in ("numpy", "msgspec", "matplotlib") if m in sys.modules)
print(core, heavy, parser, heavy2)
"""


def test_the_core_imports_nothing_of_perception_in_a_fresh_interpreter() -> None:
    out = subprocess.run([sys.executable, "-c", CORE_ONLY], capture_output=True, text=True, check=True,
                         cwd=ROOT).stdout.strip()
    assert out == "[] [] ['ioi_fsm.perception'] []", out


def all_modules() -> list[str]:
    names = []
    for pkg in ("ioi_fsm", "ioi_fsm.perception", "ioi_fsm.adapters"):
        mod = importlib.import_module(pkg)
        names.append(pkg)
        names += [m.name for m in pkgutil.walk_packages(mod.__path__, pkg + ".")
                  if not m.name.startswith("ioi_fsm.perception") or pkg == "ioi_fsm.perception"]
    return sorted(set(names))


@pytest.mark.parametrize("name", all_modules())
def test_every_public_name_exists(name: str) -> None:
    if name.endswith("transitions_machine"):
        pytest.importorskip("transitions")
    mod = importlib.import_module(name)
    missing = [n for n in getattr(mod, "__all__", []) if not hasattr(mod, n)]
    assert not missing, f"{name}.__all__ names what it does not define: {missing}"
    assert mod.__doc__, f"{name} has no docstring"
