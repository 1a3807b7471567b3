"""Diagrams: every renderer names every state and transition exactly once, paths are told
apart, highlighting works, and missing Graphviz gives a clear message."""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET

import pytest

from ioi_fsm import expr as ex
from ioi_fsm.cli import main
from ioi_fsm.diagram import (
    DiagramError,
    ToolMissingError,
    diagram,
    pretty,
    render_graphviz,
    to_dot,
    to_mermaid,
    to_plantuml,
    to_table,
)


@pytest.fixture(params=["ioi", "av_ioi"])
def spec(request, ioi_spec, av_spec):
    return ioi_spec if request.param == "ioi" else av_spec


def test_dot_names_every_state_and_transition_once(spec) -> None:
    dot = to_dot(diagram(spec))
    for s in spec.states:
        assert len(re.findall(rf'^  "{s.name}" \[id="state_{s.name}"', dot, re.M)) == 1
    edges = re.findall(r'^  "(\w+)" -> "(\w+)" \[id="tr_(\w+)"', dot, re.M)
    assert sorted(e[2] for e in edges) == sorted(t.name for t in spec.transitions)
    for src, dst, name in edges:
        t = next(t for t in spec.transitions if t.name == name)
        assert (src, dst) == (t.source, t.target)
        assert dot.count(f"<b>{name}</b>") == 1


def test_mermaid_names_every_state_and_transition_once(spec) -> None:
    mmd = to_mermaid(diagram(spec))
    assert mmd.splitlines()[3] == "stateDiagram-v2"
    decl = re.findall(r"^    (\w+) : ", mmd, re.M)
    assert sorted(decl) == sorted(s.name for s in spec.states)
    edges = re.findall(r"^    (\w+) --> (\w+) : (\w+)", mmd, re.M)
    assert sorted(e[2] for e in edges) == sorted(t.name for t in spec.transitions)
    states = {s.name for s in spec.states}
    assert all(a in states and b in states for a, b, _ in edges)
    assert mmd.count("[*] --> monitoring") == 1
    # ';' ends a Mermaid statement anywhere on a line (it once split a state description into
    # stray states when the diagram was rendered): only the entity '#59;' may contain one
    body = mmd.split("stateDiagram-v2", 1)[1]
    assert ";" not in re.sub(r"#\d+;", "", body)


def test_plantuml_and_table_cover_the_spec(spec) -> None:
    d = diagram(spec)
    puml = to_plantuml(d)
    assert puml.startswith("@startuml") and puml.rstrip().endswith("@enduml")
    for t in spec.transitions:
        assert puml.count(f"**{t.name}**") == 1
        assert to_table(d).count(f"| `{t.name}` |") == 1
    table = to_table(d)
    for t in spec.transitions:  # every row cites the transition's spec line
        assert f"{spec.source}:{t.line} |" in table


def test_paths_are_distinguishable(ioi_spec) -> None:
    dot = to_dot(diagram(ioi_spec))
    style = dict(re.findall(r'id="tr_(\w+)".*?style="(\w+)"', dot))
    assert style["audio_ioi"] == style["speech_onset"] == "dashed"
    assert style["gaze_held"] == style["gaze_ioi"] == "bold"
    assert style["gaze_lost"] == style["looked_away"] == "dotted"
    mmd = to_mermaid(diagram(ioi_spec))
    assert ": gaze_ioi (vision)" in mmd and ": audio_ioi (audio)" in mmd


def test_layout_follows_the_paper(ioi_spec) -> None:
    cols = [[s.name for s in c] for c in diagram(ioi_spec).columns()]
    # the paper's three columns, then the extension's goodbye time after IoI
    assert cols == [["monitoring"], ["vocal_attention", "visual_attention"], ["ioi"], ["closing"]]
    dot = to_dot(diagram(ioi_spec))
    assert 'rankdir=LR' in dot and '{ rank=same; "vocal_attention"; "visual_attention"; }' in dot


def test_highlight(ioi_spec) -> None:
    d = diagram(ioi_spec, highlight="visual_attention")
    assert '"visual_attention" [id="state_visual_attention", label=<<b>visual_attention</b>' in to_dot(d)
    assert 'fillcolor="#ffe08a"' in to_dot(d)
    assert "class visual_attention highlight" in to_mermaid(d)
    assert "state visual_attention #ffe08a" in to_plantuml(d)
    with pytest.raises(DiagramError, match="cannot highlight 'nowhere'"):
        diagram(ioi_spec, highlight="nowhere")


@pytest.mark.parametrize("guard, text", [
    ("not s and f and h and t1 >= delta_t1", "¬s ∧ f ∧ h ∧ t1 ≥ δ_t1"),
    ("not (s and h)", "¬(s ∧ h)"),
    ("s and h and not f and tv >= delta_v", "s ∧ h ∧ ¬f ∧ tv ≥ δ_v"),
    ("f or (s and ts == 0)", "f ∨ (s ∧ ts = 0)"),
    ("f or not s", "f ∨ ¬s"),
    ("(f or s) and ts != 0", "(f ∨ s) ∧ ts ≠ 0"),
    ("not (t1 < 2)", "¬(t1 < 2)"),
])
def test_pretty_guards(guard: str, text: str) -> None:
    e = ex.parse_expr(guard, inputs=("s", "f", "h"), timers=("t1", "tv", "ts"),
                      params={"delta_t1": 2.0, "delta_v": 0.0})
    assert pretty(e) == text


def test_missing_graphviz_is_explained(monkeypatch, ioi_spec, capsys) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(ToolMissingError, match="apt-get install graphviz"):
        render_graphviz(to_dot(diagram(ioi_spec)), "svg")
    assert main(["diagram", "ioi", "--format", "svg"]) == 3
    assert "apt-get install graphviz" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")
def test_svg_and_png_render(ioi_spec, tmp_path) -> None:
    svg = render_graphviz(to_dot(diagram(ioi_spec)), "svg").decode()
    root = ET.fromstring(svg[svg.index("<svg"):])
    ids = {el.get("id") for el in root.iter() if el.get("id")}
    assert {f"state_{s.name}" for s in ioi_spec.states} <= ids
    assert {f"tr_{t.name}" for t in ioi_spec.transitions} <= ids
    out = tmp_path / "ioi.png"
    assert main(["diagram", "spec/ioi.yaml", "--format", "png", "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_formats(capsys, tmp_path) -> None:
    for fmt, marker in [("dot", "digraph"), ("mermaid", "stateDiagram-v2"), ("plantuml", "@startuml"),
                        ("scxml", "<scxml"), ("table", "| transition |")]:
        assert main(["diagram", "av_ioi", "--format", fmt]) == 0
        assert marker in capsys.readouterr().out
    target = tmp_path / "x.mmd"
    assert main(["diagram", "ioi", "-f", "mermaid", "-o", str(target)]) == 0
    assert target.read_text().startswith("---\ntitle: ioi")
    assert main(["diagram", "ioi", "-o", str(tmp_path / "no" / "dir.dot")]) == 2
    assert "cannot write" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("plantuml") is None, reason="PlantUML is not installed")
def test_plantuml_renders(spec, tmp_path) -> None:
    """The real PlantUML accepts the output (and refuses a broken file, so the check bites)."""
    import subprocess
    good, bad = tmp_path / "good.puml", tmp_path / "bad.puml"
    good.write_text(to_plantuml(diagram(spec)))
    bad.write_text("@startuml\nmonitoring -[#zz,,]-> : :\n@enduml\n")
    r = subprocess.run(["plantuml", "-tsvg", "-failfast2", str(good)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "good.svg").read_text().count("<svg") == 1
    r = subprocess.run(["plantuml", "-tsvg", "-failfast2", str(bad)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode != 0
