"""The Runner: a frame source through detectors in lockstep into sinks, with hooks."""

from __future__ import annotations

import io

import pytest

from ioi_fsm import IoIError, builtin_spec
from ioi_fsm.perception.detectors.detector import Detector, filtered_detector
from ioi_fsm.perception.detectors.joint import JointDetector
from ioi_fsm.perception.frame import Person
from ioi_fsm.perception.io.sinks import ConsoleSink, EventLogSink
from ioi_fsm.perception.runner import Runner

FULL = builtin_spec("ioi")


class Source:
    """A made-up source: ann faces the robot for 6 s at 10 Hz (frame 20 is bad on request)."""

    def __init__(self, bad_at: int | None = None) -> None:
        self.meta: dict = {}
        self.truths: list = []
        self.skipped: list = []
        self.bad_at = bad_at

    name = "made-up"
    duration = 5.9

    def __iter__(self):
        for k in range(60):
            persons = [Person(id="ann", position=(2.0, 0.0, 1.2), yaw_deg=0.0)]
            yield (k / 10 if k != self.bad_at else "not a time"), persons, []


def test_hooks_sinks_and_lockstep_detectors() -> None:
    seen, after, log, console = [], [], io.StringIO(), io.StringIO()
    sinks = [EventLogSink(log, spec="ioi"), ConsoleSink(console)]
    runner = Runner(sinks=sinks, before_frame=lambda t, p, s: seen.append(t),
                    after_frame=lambda t, ev: after.append(len(ev)))
    result = runner.run(Source(), [Detector(FULL), filtered_detector(FULL), JointDetector(FULL)])
    assert len(seen) == len(after) == result.frames == 60 and result.person_frames == 60
    # the vision path: 2 s + 2 s after the face counts (f_on = 1 s)
    assert [d.t for d in result.detections[0]] == [pytest.approx(4.0 + Detector(FULL).config.f_on)]
    assert [d.path for d in result.detections[1]] == ["vision"]    # the filtered one too
    assert result.scored[2] and result.scored[0] is None           # the joint detector scores frames
    assert "IoI  person ann (vision path)" in console.getvalue()
    assert log.getvalue().count('"detected":true') == 1


def test_an_error_in_a_frame_is_raised_or_skipped_as_the_hook_says() -> None:
    with pytest.raises(IoIError):
        Runner().run(Source(bad_at=20), [Detector(FULL)])
    errors: list = []
    result = Runner(on_error=lambda exc, t: errors.append(t) or True).run(Source(bad_at=20), [Detector(FULL)])
    assert errors == ["not a time"] and result.frames == 60 and len(result.detections[0]) == 1


def test_the_event_log_names_each_kind_of_event() -> None:
    from ioi_fsm.perception.detectors.joint import IntentDetection
    from ioi_fsm.perception.io.events import EventLog

    log = io.StringIO()
    det, events = Detector(FULL), []
    for k in range(11):  # ann speaks, then her face counts: five transitions and a focus change
        events += det.step(k / 10, [{"id": "ann", "position": [2.0, 0.0, 1.2], "yaw_deg": 0.0}],
                           [{"azimuth_deg": 0.0}])
    EventLog(log, spec="ioi").write([*events, IntentDetection("ann", 0.2, "vision", 0.98, "attending")])
    kinds = [line.split('"event":"')[1].split('"')[0] for line in log.getvalue().splitlines()[1:]]
    assert kinds == ["transition"] * 5 + ["focus", "intent"]
