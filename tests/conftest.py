from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from ioi_fsm import Program, Spec, load_spec

# In CI (CI=true) property tests are derandomized: the same examples every run, so a landing
# never depends on luck; locally they explore new examples each time.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") == "true":
    settings.load_profile("ci")



def pytest_configure(config: pytest.Config) -> None:
    """The tests that press Ctrl-C on a command (SIGINT to a child process) need the children
    to take SIGINT. A suite started as a background job of a non-interactive shell (``cmd &``
    in a script) inherits SIGINT ignored, and an ignored signal stays ignored across exec, so
    every such child would ignore it (and Python would not make it a KeyboardInterrupt): give
    this process its default handler, which exec resets to the default action."""
    import signal
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


ROOT = Path(__file__).resolve().parent.parent
# tests/plugins/ holds example extensions that register themselves when imported: only the
# tests that use them import them (and undo it), never the collection of doctests
collect_ignore = ["plugins"]
SPECS = ROOT / "spec"


@pytest.fixture(scope="session")
def ioi_spec() -> Spec:
    return load_spec(SPECS / "ioi.yaml")


@pytest.fixture(scope="session")
def av_spec() -> Spec:
    return load_spec(SPECS / "av_ioi.yaml")


@pytest.fixture(scope="session")
def ioi_program(ioi_spec: Spec) -> Program:
    return Program(ioi_spec)


def spec_text(name: str = "ioi.yaml") -> str:
    return (SPECS / name).read_text(encoding="utf-8")


def edit(text: str, old: str, new: str) -> str:
    """Replace exactly one occurrence (so a test fails loudly if the spec changes under it)."""
    assert text.count(old) == 1, f"expected exactly one {old!r} in the spec"
    return text.replace(old, new)


def drop_transition(text: str, name: str) -> str:
    """Remove the transition block ``- name: NAME`` (up to the next item or section)."""
    lines = text.splitlines(keepends=True)
    start = next(i for i, ln in enumerate(lines) if ln.strip() == f"- name: {name}")
    end = start + 1
    while end < len(lines) and not lines[end].lstrip().startswith(("- name:", "#")) \
            and not (lines[end].strip() and not lines[end].startswith(" ")):
        end += 1
    return "".join(lines[:start] + lines[end:])
