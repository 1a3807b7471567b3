"""Docs that cannot drift: generated files are current (they are also the renderers' golden
files), and the shell commands shown in the README and docs run as shown.
(The Python examples in README.md and docs/*.md run as doctests: see pyproject.toml.)"""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

spec_ = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
assert spec_ is not None and spec_.loader is not None
generate = importlib.util.module_from_spec(spec_)
spec_.loader.exec_module(generate)


@pytest.mark.parametrize("path", sorted(generate.text_artifacts()), ids=lambda p: str(p.relative_to(ROOT)))
def test_generated_file_is_current(path: Path) -> None:
    """Golden files and docs in one: regenerate with `make docs` after changing a spec or a renderer."""
    want = generate.text_artifacts()[path]
    assert path.exists(), f"{path.relative_to(ROOT)} is missing: run `make docs`"
    assert path.read_text(encoding="utf-8") == want, f"{path.relative_to(ROOT)} is stale: run `make docs`"


@pytest.mark.parametrize("name", generate.SPECS)
def test_committed_svg_was_drawn_from_the_current_dot(name: str) -> None:
    base = ROOT / "docs" / "diagrams" / name
    assert generate.svg_is_current(base.with_suffix(".svg"), base.with_suffix(".dot").read_text()), \
        f"docs/diagrams/{name}.svg is stale: run `make docs` (needs Graphviz)"


def test_stale_files_are_detected(tmp_path, monkeypatch) -> None:
    svg = tmp_path / "x.svg"
    svg.write_text("<!-- drawn from DOT sha256 " + "0" * 64 + " -->\n<svg/>")
    assert not generate.svg_is_current(svg, "digraph {}")
    assert generate.replace_block(f"a\n{generate.BEGIN}\nold\n{generate.END}\nb", "new") == \
        f"a\n{generate.BEGIN}\nnew\n{generate.END}\nb"


def test_model_page_cites_every_equation_and_backward_transition() -> None:
    text = (ROOT / "docs" / "model.md").read_text()
    block = text.split(generate.BEGIN)[1].split(generate.END)[0]
    for cite in ("eq. (2)", "eq. (3)", "eqs. (4)-(5)", "eq. (6)", "IV-A (backward)", "IV-B (backward)"):
        assert cite in block
    for name in ("speech_lost", "no_frontal_face", "gaze_lost", "gaze_held", "gaze_ioi", "audio_ioi"):
        assert re.search(rf"`{name}` \| `[^`]+` \| spec/ioi\.yaml:\d+ \|", block)


def shell_examples() -> dict[str, list[str]]:
    """Every `.venv/bin/ioi ...` line of the README's and docs' sh blocks, by file, in order."""
    found: dict[str, list[str]] = {}
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for block in re.findall(r"```sh\n(.*?)```", md.read_text(), re.S):
            for line in block.splitlines():
                cmd = line.split("#", 1)[0].strip()
                if cmd.startswith(".venv/bin/ioi "):
                    found.setdefault(md.name, []).append(cmd)
    return found


@pytest.mark.parametrize("where", sorted(shell_examples()))
def test_shell_examples_run_as_shown(where: str, tmp_path: Path) -> None:
    """Run a file's commands in order, in a scratch folder that has the repository's spec/
    (so what they write goes there, and a later command can read what an earlier one wrote)."""
    import shutil
    exe = Path(sys.executable).parent / "ioi"
    if not exe.exists():
        pytest.skip("console script not installed")
    (tmp_path / "spec").symlink_to(ROOT / "spec")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "examples").symlink_to(ROOT / "docs" / "examples")
    _example_inputs(tmp_path)
    for cmd in shell_examples()[where]:
        argv = shlex.split(cmd)
        argv[0] = str(exe)
        if any(a in ("svg", "png") for a in argv) and not shutil.which("dot"):
            continue  # needs Graphviz
        r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, f"{where}: {cmd}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        assert "Traceback" not in r.stderr


def _example_inputs(folder: Path) -> None:
    """The input files the docs' examples name: a 7-channel recording and an array file."""
    import wave

    import numpy as np

    from ioi_fsm.perception.audio.arrays import PRESETS
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((7, 16000)) * 3000).astype("<i2")
    with wave.open(str(folder / "room.wav"), "wb") as w:
        w.setnchannels(7)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(x.T.tobytes())
    mics = "\n".join(f"  - [{x:.4f}, {y:.4f}, {z:.4f}]" for x, y, z in PRESETS["kinect7"].positions)
    (folder / "my_array.yaml").write_text(f"name: my_array\nmics:\n{mics}\n")
    _example_images(folder)


def _example_images(folder: Path) -> None:
    """docs/vision.md's inputs: a photograph, a folder of frames, a short video and intrinsics
    (scikit-image's astronaut; skipped where OpenCV or scikit-image is missing)."""
    try:
        import cv2
        from skimage import data
    except ImportError:
        return
    import numpy as np
    img = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(folder / "photo.jpg"), img)
    (folder / "frames").mkdir()
    video = cv2.VideoWriter(str(folder / "clip.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (512, 512))
    for i in range(8):
        frame = cv2.warpAffine(img, np.float32([[1, 0, 2 * i], [0, 1, 0]]), (512, 512),
                               borderMode=cv2.BORDER_REFLECT)
        cv2.imwrite(str(folder / "frames" / f"f{i:02d}.png"), frame)
        video.write(frame)
    video.release()
    (folder / "camera_info.yaml").write_text(
        "image_width: 512\nimage_height: 512\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [443.4, 0, 255.5, 0, 443.4, 255.5, 0, 0, 1]\n")
