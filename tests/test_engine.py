"""The engine on the paper's situations, with exact frame times (8 Hz: binary-exact floats)."""

from __future__ import annotations

import json
import math

import pytest

from ioi_fsm import (
    Machine,
    MachineState,
    ObservationError,
    Program,
    SnapshotError,
    TimeWentBackwards,
    advance,
    builtin_spec,
)

DT = 0.125  # exactly representable, so timer arithmetic in seconds is exact


def obs(letters: str) -> dict[str, bool]:
    return {c: True for c in letters}


def run(program: Program, script: list[tuple[float, str]], *, until: float) -> list[tuple[float, str, str]]:
    """Frames every DT; ``script`` gives (from time, inputs). Returns (t, transition, target)."""
    m = Machine(program, person="p")
    out = []
    k = 0
    while (t := k * DT) <= until:
        current = [letters for start, letters in script if start <= t][-1]
        out += [(t, e.transition, e.target) for e in m.step(t, obs(current))]
        k += 1
    return out


def test_vision_path_takes_delta_t1_plus_delta_t2(ioi_program: Program) -> None:
    got = run(ioi_program, [(0, "h"), (1.0, "fh")], until=8)
    assert got == [(3.0, "gaze_held", "visual_attention"), (5.0, "gaze_ioi", "ioi")]


def test_vision_path_follows_parameters(ioi_spec) -> None:
    from conftest import spec_text
    from ioi_fsm import parse_spec
    prog = Program(parse_spec(spec_text(), params={"delta_t1": 3.0, "delta_t2": 2.5}))
    got = run(prog, [(0, "h"), (1.0, "fh")], until=9)
    assert got == [(4.0, "gaze_held", "visual_attention"), (6.5, "gaze_ioi", "ioi")]


def test_audio_path_completes_in_one_frame(ioi_program: Program) -> None:
    m = Machine(ioi_program, person="bob")
    assert m.step(0.0, obs("h")) == ()
    events = m.step(0.125, obs("sfh"))
    # as the paper draws it: vocal attention, visual attention at the localized position, IoI
    assert [(e.source, e.target) for e in events] == [("monitoring", "vocal_attention"),
                                                      ("vocal_attention", "visual_attention"),
                                                      ("visual_attention", "ioi")]
    ioi = events[-1]
    assert ioi.detected and ioi.path == "audio" and ioi.person == "bob" and ioi.t == 0.125
    assert ioi.inputs == {"s": True, "f": True, "h": True, "e": False}
    assert ioi.timers["ts"] == 0.0  # the speech onset


def test_speech_without_frontal_face_is_rejected(ioi_program: Program) -> None:
    """Talking to someone else: vocal attention, then straight back (Sec. IV-A)."""
    got = run(ioi_program, [(0, "h"), (0.5, "sh")], until=5)
    assert got == [(0.5, "speech_onset", "vocal_attention"), (0.5, "no_frontal_face", "monitoring")]


def test_turning_to_the_robot_while_speaking_is_eq2(ioi_program: Program) -> None:
    got = run(ioi_program, [(0, "sh"), (1.5, "sfh")], until=3)
    assert got[-3:] == [(1.5, "faces_while_speaking", "vocal_attention"),
                        (1.5, "speaker_localized", "visual_attention"), (1.5, "audio_ioi", "ioi")]


def test_short_glances_do_not_trigger(ioi_program: Program) -> None:
    got = run(ioi_program, [(0, "h"), (1.0, "fh"), (2.875, "h")], until=8)
    assert got == []  # 1.875 s of frontal face < delta_t1
    got = run(ioi_program, [(0, "h"), (1.0, "fh"), (4.0, "h")], until=8)
    assert got == [(3.0, "gaze_held", "visual_attention"), (4.0, "gaze_lost", "monitoring")]


def test_radio_means_no_speech_for_anyone(ioi_program: Program) -> None:
    """An unassociated sound never sets s, so a silent person facing away stays put."""
    assert run(ioi_program, [(0, "h")], until=10) == []


def test_vocal_wait_extension(ioi_spec) -> None:
    """delta_v > 0: the speaker may turn to the robot a little after starting to speak."""
    from conftest import spec_text
    from ioi_fsm import parse_spec
    prog = Program(parse_spec(spec_text(), params={"delta_v": 0.5}))
    got = run(prog, [(0, "h"), (1.0, "sh"), (1.25, "sfh")], until=2)
    assert got == [(1.0, "speech_onset", "vocal_attention"),
                   (1.25, "speaker_localized", "visual_attention"), (1.25, "audio_ioi", "ioi")]
    got = run(prog, [(0, "h"), (1.0, "sh")], until=2)
    assert got == [(1.0, "speech_onset", "vocal_attention"), (1.5, "no_frontal_face", "monitoring")]
    got = run(prog, [(0, "h"), (1.0, "sh"), (1.25, "h")], until=2)
    assert got[-1] == (1.25, "speech_lost", "monitoring")


@pytest.fixture(scope="module")
def no_goodbye(ioi_spec) -> Program:
    """The shipped spec without the goodbye time (delta_close 0, as the paper preset)."""
    return Program(builtin_spec("ioi", params={"delta_close": 0.0}))


def test_ioi_ends_when_looking_away_lost_or_ended(no_goodbye: Program) -> None:
    ioi_program = no_goodbye
    got = run(ioi_program, [(0, "sfh"), (1.0, "h")], until=6)
    assert got[-1] == (3.0, "looked_away", "monitoring")  # delta_away = 2 s
    got = run(ioi_program, [(0, "sfh"), (1.0, "")], until=2)
    assert got[-1] == (1.0, "person_lost", "monitoring")
    got = run(ioi_program, [(0, "sfh"), (1.0, "fhe"), (1.125, "fh")], until=2)
    # delta_close 0 here: through the goodbye time to monitoring within the same step
    assert got[-2:] == [(1.0, "interaction_ended", "closing"), (1.0, "closed", "monitoring")]


def test_no_retrigger_without_fresh_evidence(no_goodbye: Program) -> None:
    """After the application ends the interaction, the same gaze or speech does not count."""
    ioi_program = no_goodbye
    silent = run(ioi_program, [(0, "sfh"), (0.5, "fh"), (1.0, "fhe"), (1.125, "fh")], until=8)
    ends = [g for g in silent if g[1] == "interaction_ended"]
    assert ends == [(1.0, "interaction_ended", "closing")]
    again = [g for g in silent if g[0] > 1.0]
    # a new full delta_t1 + delta_t2 of gaze, counted from the end
    assert again == [(3.0, "gaze_held", "visual_attention"), (5.0, "gaze_ioi", "ioi")]
    talking = run(ioi_program, [(0, "sfh"), (1.0, "sfhe"), (1.125, "sfh")], until=8)
    again = [g for g in talking if g[0] > 1.0]
    # continued speech is not a new onset: only a new delta_t1 + delta_t2 of gaze counts
    # (before, this re-entered IoI after delta_t1 alone; the fresh-evidence invariants of
    # the spec now prove that it cannot)
    assert again == [(3.0, "gaze_held", "visual_attention"), (5.0, "gaze_ioi", "ioi")]
    # a new utterance in visual attention is fresh evidence
    late = run(ioi_program, [(0, "sfh"), (1.0, "sfhe"), (1.125, "sfh"), (3.5, "fh"), (3.75, "sfh")],
               until=5)
    assert [g for g in late if g[0] > 1.0] == [(3.0, "gaze_held", "visual_attention"),
                                              (3.75, "audio_ioi", "ioi")]
    # a new utterance is fresh evidence
    pause = run(ioi_program, [(0, "sfh"), (1.0, "fhe"), (1.125, "fh"), (1.5, "sfh")], until=2)
    assert pause[-1] == (1.5, "audio_ioi", "ioi")


def test_the_goodbye_time(ioi_program: Program) -> None:
    """After the application's e the machine waits delta_close (3 s in the shipped spec) in
    closing: a reply said while facing the robot starts nothing, and the speech that goes on
    after it is no onset; a new utterance after the goodbye time is."""
    dc = ioi_program.spec.param("delta_close")
    assert dc == 3.0
    # the goodbye: speaking and facing from 1.25 s, just after the end at 1.0 s
    bye = run(ioi_program, [(0, "sfh"), (0.5, "fh"), (1.0, "fhe"), (1.125, "fh"), (1.25, "sfh")],
              until=8)
    after = [g for g in bye if g[0] > 1.0]
    # closed after delta_close; the speech that began in closing is no onset, so only a new
    # delta_t1 + delta_t2 of gaze, counted from the end of the goodbye time, reaches IoI
    assert after == [(1.0 + dc, "closed", "monitoring"), (3.0 + dc, "gaze_held", "visual_attention"),
                     (5.0 + dc, "gaze_ioi", "ioi")]
    # nothing leaves closing before delta_close, whatever the person does
    for letters in ("sfh", "fh", "sh", "h", "sfhe"):
        got = run(ioi_program, [(0, "sfh"), (1.0, "fhe"), (1.125, letters)], until=1.0 + dc - DT)
        assert got[-1] == (1.0, "interaction_ended", "closing"), letters
    # a new utterance after the goodbye time is fresh evidence
    again = run(ioi_program, [(0, "sfh"), (1.0, "fhe"), (1.125, "fh"), (1.0 + dc + 0.5, "sfh")],
                until=1.0 + dc + 1)
    assert again[-1] == (1.0 + dc + 0.5, "audio_ioi", "ioi")
    # a person lost in the goodbye time goes back to monitoring at once
    gone = run(ioi_program, [(0, "sfh"), (1.0, "fhe"), (1.5, "")], until=2)
    assert gone[-1] == (1.5, "closed", "monitoring")
    # looking away or leaving ends an IoI without a goodbye time
    away = run(ioi_program, [(0, "sfh"), (1.0, "h")], until=6)
    assert away[-1] == (3.0, "looked_away", "monitoring")


def test_time_going_backwards_names_both_times(ioi_program: Program) -> None:
    m = Machine(ioi_program, person="carol")
    m.step(5.0, obs("h"))
    m.step(5.0, obs("h"))  # equal times are allowed
    with pytest.raises(TimeWentBackwards) as info:
        m.step(4.5, obs("h"))
    assert "person 'carol'" in str(info.value) and "4.5" in str(info.value) and "5.0" in str(info.value)
    assert info.value.previous == 5.0 and info.value.given == 4.5
    assert m.t == 5.0  # nothing lost
    for bad in (math.nan, math.inf, "1.0", None):
        with pytest.raises(ObservationError, match="finite number"):
            m.step(bad, obs("h"))  # type: ignore[arg-type]


def test_bad_observations_are_refused(ioi_program: Program) -> None:
    m = Machine(ioi_program)
    with pytest.raises(ObservationError, match=r"unknown input\(s\) \['x'\]"):
        m.step(0.0, {"x": True})
    with pytest.raises(ObservationError, match="must be a boolean"):
        m.step(0.0, {"s": "yes"})
    with pytest.raises(ObservationError, match="out of range"):
        m.step(0.0, 99)
    with pytest.raises(ObservationError, match="mapping"):
        m.step(0.0, ["s"])  # type: ignore[arg-type]
    assert m.step(0.0, {"s": 0, "f": 1, "h": 1}) == ()  # 0/1 are fine


def test_snapshot_round_trip_is_exact(ioi_program: Program) -> None:
    m = Machine(ioi_program, person="dana", t=0.1)
    for k in range(1, 40):
        m.step(0.1 * k, obs("fh"))
    data = json.loads(json.dumps(m.snapshot()))
    r = Machine.restore(ioi_program, data)
    assert r.value() == m.value() and r.person == "dana"
    for k in range(40, 80):
        t = 0.1 * k
        letters = "sfh" if k == 60 else "fh"
        assert r.step(t, obs(letters)) == m.step(t, obs(letters))
    assert r.value() == m.value()


def test_snapshot_from_another_spec_is_refused(ioi_program: Program, av_spec) -> None:
    data = Machine(ioi_program).snapshot()
    with pytest.raises(SnapshotError, match="another spec"):
        Machine.restore(Program(av_spec), data)
    with pytest.raises(SnapshotError, match="not an ioi-machine"):
        Machine.restore(ioi_program, {"format": "x"})
    broken = dict(data, state="nowhere")
    with pytest.raises(SnapshotError, match="unknown state"):
        Machine.restore(ioi_program, broken)


def test_advance_is_pure(ioi_program: Program) -> None:
    s0 = Machine(ioi_program).value()
    s1, ev1 = advance(ioi_program, s0, 0.0, obs("sfh"))
    s1b, ev1b = advance(ioi_program, s0, 0.0, obs("sfh"))
    assert (s1, ev1) == (s1b, ev1b)
    assert s0 == Machine(ioi_program).value()  # the input value is untouched
    assert s1.state == "ioi" and isinstance(s1, MachineState)


def test_ticks_and_seconds_agree(ioi_spec) -> None:
    """The model checker runs the engine in ticks; at an exact period it equals seconds."""
    sec, tick = Program(ioi_spec), Program(ioi_spec, time_unit=DT)
    a, b = Machine(sec), Machine(tick)
    pattern = ["h"] * 3 + ["fh"] * 40 + ["sfh"] * 2 + ["h"] * 30 + ["sh", "sfh"] + ["fhe"] + ["fh"] * 50
    for k, letters in enumerate(pattern):
        ea, eb = a.step(k * DT, obs(letters)), b.step(k, obs(letters))
        assert [e.transition for e in ea] == [e.transition for e in eb]
        assert a.state == b.state


def test_builtin_specs_match_repository_files(ioi_spec, av_spec) -> None:
    assert builtin_spec("ioi").digest == ioi_spec.digest
    assert builtin_spec("av_ioi").digest == av_spec.digest


def test_av_ioi_never_detects_a_silent_gazer(av_spec) -> None:
    assert run(Program(av_spec), [(0, "h"), (1.0, "fh")], until=20) == []
    assert run(Program(av_spec), [(0, "h"), (1.0, "sfh")], until=2)[-1] == (1.0, "audio_ioi", "ioi")
