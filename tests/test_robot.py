"""Several people: arbitration, the robot-level state, release and flat memory."""

from __future__ import annotations

import json
import tracemalloc

import pytest

from ioi_fsm import Event, FocusEvent, Program, Robot, TimeWentBackwards

DT = 0.125


def o(letters: str) -> dict[str, bool]:
    return {c: True for c in letters}


def focus_changes(events: list) -> list[tuple[str | None, str | None]]:
    return [(e.person, e.path) for e in events if isinstance(e, FocusEvent)]


def test_audio_beats_vision_in_the_same_frame(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    assert r.path_priority == ("audio", "vision")
    r.step(0.0, {"vis": o("h"), "aud": o("h")})
    for k in range(1, 18):  # vis faces the robot from t = 0.125: visual attention at t = 2.125
        r.step(k * DT, {"vis": o("fh"), "aud": o("h")})
    assert r.persons["vis"] == "visual_attention" and r.state == "visual_attention"
    for k in range(18, 33):
        r.step(k * DT, {"vis": o("fh"), "aud": o("h")})
    # at t = 4.125 vis completes the vision path and aud speaks while facing: both enter IoI
    events = r.step(33 * DT, {"vis": o("fh"), "aud": o("sfh")})
    entered = sorted(e.person for e in events if isinstance(e, Event) and e.detected)
    assert entered == ["aud", "vis"]
    assert focus_changes(events) == [("aud", "audio")]
    assert r.focus == "aud" and r.state == "ioi"


def test_focus_is_kept_then_passed_on(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    r.step(0.0, {"a": o("sfh"), "b": o("h")})
    assert r.focus == "a"
    ev = r.step(0.125, {"a": o("fh"), "b": o("sfh")})  # b qualifies while a holds the focus
    assert r.persons["b"] == "ioi" and r.focus == "a" and focus_changes(ev) == []
    ev = r.step(0.25, {"b": o("fh")})  # a leaves: released, focus passes to b
    assert focus_changes(ev) == [(None, None), ("b", "audio")]
    assert r.focus == "b" and "a" not in r.persons


def test_ties_go_to_the_person_tracked_longest_then_id(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    r.step(0.0, {"zed": o("h")})
    r.step(0.125, {"zed": o("h"), "amy": o("h")})
    ev = r.step(0.25, {"zed": o("sfh"), "amy": o("sfh")})
    assert focus_changes(ev) == [("zed", "audio")]  # seen first, despite the id order
    r2 = Robot(ioi_program)
    ev = r2.step(0.0, {"zed": o("sfh"), "amy": o("sfh")})
    assert focus_changes(ev) == [("amy", "audio")]


def test_frame_order_does_not_matter(ioi_program: Program) -> None:
    a, b = Robot(ioi_program), Robot(ioi_program)
    frames = [{"x": o("sfh"), "y": o("fh"), "z": o("h")}, {"y": o("sfh"), "x": o("")}]
    out_a = [a.step(k * DT, f) for k, f in enumerate(frames)]
    out_b = [b.step(k * DT, dict(reversed(list(f.items())))) for k, f in enumerate(frames)]
    assert out_a == out_b


def test_lost_person_is_released_and_memory_stays_flat(ioi_program: Program) -> None:
    """A robot running for days sees thousands of track ids; it keeps only those in view."""
    r = Robot(ioi_program)
    t = 0.0

    def visit(i: int, frames: int = 6) -> None:
        nonlocal t
        pid = f"track-{i}"
        for k in range(frames):
            r.step(t, {pid: o("sfh" if k == 2 else "fh"), "resident": o("h")})
            t += DT
        r.step(t, {"resident": o("h")})  # the track ends
        t += DT

    for i in range(200):
        visit(i)
    tracemalloc.start()
    base = tracemalloc.take_snapshot()
    for i in range(200, 5200):
        visit(i)
        assert len(r) <= 2
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(base, "filename"))
    tracemalloc.stop()
    assert set(r.persons) == {"resident"}
    assert grown < 64 * 1024, f"memory grew by {grown} bytes over 5000 visitors"


def test_robot_state_is_the_projection(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    assert r.state == "monitoring"
    r.step(0.0, {"a": o("h")})
    assert r.state == "monitoring"
    for k in range(1, 18):
        r.step(k * DT, {"a": o("fh")})
    assert r.state == "visual_attention"


def test_robot_snapshot_round_trip(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    for k in range(30):
        r.step(k * DT, {"a": o("fh"), "b": o("sfh" if k == 5 else "h")})
    data = json.loads(json.dumps(r.snapshot()))
    r2 = Robot.restore(ioi_program, data)
    assert r2.persons == r.persons and r2.focus == r.focus
    for k in range(30, 60):
        f = {"a": o("fh")} if k < 45 else {"b": o("fh")}
        assert r.step(k * DT, f) == r2.step(k * DT, f)


def test_robot_time_must_not_go_backwards(ioi_program: Program) -> None:
    r = Robot(ioi_program)
    r.step(2.0, {"a": o("h")})
    with pytest.raises(TimeWentBackwards, match="t=1.0 after t=2.0"):
        r.step(1.0, {"a": o("h")})
    assert r.persons == {"a": "monitoring"}


def test_the_same_frame_again_is_skipped_until_a_timer_could_fire(ioi_program: Program) -> None:
    """The quiet shortcut is taken (and the gaze timers still fire on time)."""
    r = Robot(ioi_program)
    bits = ioi_program.encode({"f": True, "h": True})
    skipped, fired = 0, []
    for k in range(41):
        skipped += k > 0 and k / 10 < r._quiet and {"a": bits} == r._last
        fired += [e.target for e in r.step(k / 10, {"a": bits}) if hasattr(e, "target")]
    assert fired == ["visual_attention", "ioi"] and skipped > 30
    assert r.machine("a").t == 4.0  # brought up to date when read
