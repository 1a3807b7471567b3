"""The middleware-neutral node core: messages in any order within the reorder window give the
detector's own events; late, malformed and looping input is counted, never a crash."""

from __future__ import annotations

import random

from ioi_fsm import Event, Program, builtin_spec
from ioi_fsm.adapters.node_core import NodeCore, NodeSettings
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.simulation.simulator import make_session

PROGRAM = Program(builtin_spec("ioi"))


def _session_frames(seed: int = 3) -> list:
    return list(make_session(seed).frames())


def _reference(frames: list) -> list:
    det = Detector(PROGRAM)
    out = []
    for f in frames:
        for e in det.process(f[0], f[1], f[2]):
            if isinstance(e, Event) and e.detected:
                out.append((f[0], e.person, e.path))
    return out


def _core() -> tuple[NodeCore, list, list]:
    """A core whose frames take only the sounds stamped with them (the simulator's frames
    carry their own sounds), so that it must give the detector's own events."""
    hits: list = []
    errors: list = []

    def on_events(t: float, events: list) -> None:
        hits.extend((t, e.person, e.path) for e in events if isinstance(e, Event) and e.detected)
    core = NodeCore(lambda: Detector(PROGRAM), settings=NodeSettings(sound_hold_s=0.0), on_events=on_events,
                    on_error=errors.append)
    return core, hits, errors


def test_messages_in_order_give_the_detectors_events() -> None:
    frames = _session_frames()
    core, hits, errors = _core()
    for t, persons, sounds in frames:
        if sounds:
            core.sounds(t, sounds)
        core.persons(t, persons)
    core.flush()
    assert hits == _reference(frames) and hits and not errors
    d = core.diagnostics()
    assert d["frames"] == len(frames) and d["late"] == d["malformed"] == d["resets"] == 0


def test_out_of_order_within_the_window_changes_nothing() -> None:
    """Every message arrives up to 60 ms late, in shuffled order (the window is 100 ms)."""
    frames = _session_frames()
    msgs = []
    rng = random.Random(1)
    for t, persons, sounds in frames:
        msgs.append((t + rng.uniform(0, 0.06), "persons", t, persons))
        if sounds:
            msgs.append((t + rng.uniform(0, 0.06), "sounds", t, sounds))
    msgs.sort(key=lambda m: m[0])
    core, hits, _ = _core()
    for _arrival, kind, t, payload in msgs:
        getattr(core, kind)(t, payload)
    core.flush()
    assert hits == _reference(frames)
    assert core.diagnostics()["late"] == 0


def test_late_malformed_bounded_and_looping_input() -> None:
    frames = _session_frames()[:200]
    core, hits, errors = _core()
    for t, persons, _s in frames[:100]:
        core.persons(t, persons)
    core.persons(frames[96][0], frames[96][1])                  # late: before frames handed on
    core.persons(frames[99][0] + 0.1, [{"id": "p", "position": [1, "x", 0]}])   # malformed
    core.sounds(frames[99][0] + 0.1, [{"azimuth_deg": "left"}])
    d = core.diagnostics()
    assert d["late"] == 1 and d["malformed"] == 2 and len(errors) == 2
    for t, persons, _s in frames[:50]:                           # the bag starts again
        core.persons(t, persons)
    core.flush()
    d = core.diagnostics()
    assert d["resets"] == 1 and any("time went back" in e for e in errors)
    small = NodeCore(lambda: Detector(PROGRAM), settings=NodeSettings(reorder_s=1e5, max_pending=5))
    for t, persons, _s in frames[:20]:
        small.persons(t, persons)
    assert small.diagnostics()["pending"] == 5 and small.diagnostics()["forced"] == 15


def test_given_inputs_and_latency() -> None:
    """The application's e goes with the first frame at or after it; the runtime's clock
    only measures the latency."""
    ticks = iter(range(10_000))
    core = NodeCore(lambda: Detector(PROGRAM), clock=lambda: next(ticks) / 1000)
    frames = _session_frames()[:30]
    for t, persons, _s in frames:
        core.persons(t, persons)
        if persons and t > 1.0 and core.counts["given"] == 0:
            core.given(t, "e", [persons[0].id])
    core.flush()
    d = core.diagnostics()
    assert d["given"] == 1 and d["latency_ms"]["median"] >= 0


def test_a_detector_that_fails_is_replaced_not_a_crash() -> None:
    """A frame the detector cannot take (a restored state that turned out wrong): counted,
    said, and the next frames go to a fresh detector."""
    frames = _session_frames()[:50]
    made: list = []
    errors: list = []

    def make():
        det = Detector(PROGRAM)
        if not made:
            def broken(*_a, **_k):
                raise ArithmeticError("math domain error")
            det.process = broken
        made.append(det)
        return det
    core = NodeCore(make, on_error=errors.append, settings=NodeSettings(reorder_s=0.0))
    for t, persons, _s in frames:
        core.persons(t, persons)
    core.flush()
    d = core.diagnostics()
    assert d["detector_errors"] == 1 and d["frames"] == len(frames) and len(made) == 2
    assert any("the detector failed" in e and "ArithmeticError" in e for e in errors)
