"""Detector snapshots (``ioi-detector``): a detector restored from a snapshot taken at any
frame goes on exactly as the one that was never stopped (deterministic and filtered, JSON in
between); a snapshot of other settings, or one tampered with, is refused before anything
changes."""

from __future__ import annotations

import json

import pytest

from ioi_fsm import Program, builtin_spec
from ioi_fsm.errors import SnapshotError
from ioi_fsm.perception.detectors.detector import Detector, filtered_detector
from ioi_fsm.perception.detectors.snapshot import detector_snapshot, restore_detector
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.simulation.simulator import make_session

PROGRAM = Program(builtin_spec("ioi"))


def _events(det, frames) -> list:
    return [(f[0], e.to_json()) for f in frames for e in det.process(*f)]


@pytest.mark.parametrize("make", [lambda: Detector(PROGRAM), lambda: filtered_detector(PROGRAM),
                                  lambda: Detector(PROGRAM, config=PerceptionConfig(f_gap=0.3, s_gap=0.2))],
                         ids=["deterministic", "filtered", "with-gaps"])
@pytest.mark.parametrize("seed", [3, 8])
def test_a_restored_detector_goes_on_exactly(make, seed: int) -> None:
    frames = list(make_session(seed).frames())
    whole = _events(make(), frames)
    for cut in (1, 57, len(frames) // 3, len(frames) // 2 + 13, len(frames) - 2):
        a = make()
        before = _events(a, frames[:cut])
        snap = json.loads(json.dumps(detector_snapshot(a), allow_nan=False))
        b = make()
        restore_detector(b, snap)
        assert b.robot.persons == a.robot.persons and list(b.front.tracks) == list(a.front.tracks)
        assert before + _events(b, frames[cut:]) == whole, cut


def test_a_snapshot_of_other_settings_or_tampered_with_is_refused() -> None:
    frames = list(make_session(3).frames())[:400]
    a = Detector(PROGRAM)
    _events(a, frames)
    snap = json.loads(json.dumps(detector_snapshot(a)))
    other = Detector(PROGRAM, config=PerceptionConfig().with_values({"s_on": "0.4"}))
    with pytest.raises(SnapshotError, match="other config"):
        restore_detector(other, snap)
    with pytest.raises(SnapshotError, match="other decision"):
        restore_detector(filtered_detector(PROGRAM), snap)
    fresh = Detector(PROGRAM)
    changed = json.loads(json.dumps(snap))
    changed["front"]["tracks"][0][2]["out"] = 3
    with pytest.raises(SnapshotError, match="does not match its sha256"):
        restore_detector(fresh, changed)
    # one made to look intact (its digest computed again) is still checked value by value
    from ioi_fsm.perception.detectors.snapshot import _digest
    for key, value, why in (("since", [1.0], r"since: a list of \d values"),
                            ("out", "all", "out: a whole number"), ("out", 10**400, "out: a whole number"),
                            ("__class__", 1, "no field '__class__'"),
                            ("last_seen", {"float": "nan"}, "nan where a finite number belongs"),
                            ("since", ["x", None, None], "times .numbers. or null"),
                            ("gaps", [9.0, 9.0, 9.0], "gaps: made with other settings"),
                            ("cues", [[1, 9.0, 9.0]], "cues: made with other settings")):
        bad = json.loads(json.dumps(snap))
        bad["front"]["tracks"][0][2][key] = value
        bad["sha256"] = _digest(bad)
        with pytest.raises(SnapshotError, match=why):
            restore_detector(fresh, bad)
    for broken in ({}, {"format": "ioi-detector", "version": 1}, [], None):
        with pytest.raises(SnapshotError):
            restore_detector(fresh, broken)
    # nothing changed: the refused restores left a fresh detector
    assert not fresh.front.tracks and _events(fresh, frames) == _events(Detector(PROGRAM), frames)


def test_a_snapshot_from_before_the_gaps_restores_as_gap_zero() -> None:
    """A snapshot written before ``f_gap``/``s_gap`` existed was taken with no gaps: it fits a
    detector whose gaps are 0 and goes on exactly; one with a gap refuses it and says which."""
    from ioi_fsm.perception.detectors.snapshot import _digest
    frames = list(make_session(3).frames())
    cut, none = 400, PerceptionConfig(f_gap=0.0, s_gap=0.0, f_lead_on=None)
    a = Detector(PROGRAM, config=none)
    whole = _events(Detector(PROGRAM, config=none), frames)
    before = _events(a, frames[:cut])
    old = json.loads(json.dumps(detector_snapshot(a)))
    for name in ("f_gap", "s_gap", "f_lead_on"):
        del old["config"][name]
    for _pid, _kind, slots in old["front"]["tracks"]:
        for slot in ("gaps", "absent", "lead", "lead_run"):
            slots.pop(slot, None)
    old["sha256"] = _digest(old)
    b = Detector(PROGRAM, config=none)
    restore_detector(b, old)
    assert before + _events(b, frames[cut:]) == whole
    with pytest.raises(SnapshotError, match=r"f_gap 0.0, this detector's 0.2"):
        restore_detector(Detector(PROGRAM, config=PerceptionConfig(f_gap=0.2)), old)


def test_a_snapshot_with_the_lead_rule_refuses_other_settings_and_bad_times() -> None:
    from ioi_fsm.perception.detectors.snapshot import _digest
    frames = list(make_session(3).frames())
    lead = PerceptionConfig(f_lead_on=0.4)
    a = Detector(PROGRAM, config=lead)
    _events(a, frames[:300])
    snap = json.loads(json.dumps(detector_snapshot(a)))
    for other, says in ((PerceptionConfig(), "f_lead_on 0.4, this detector's 0.2"),
                        (PerceptionConfig(f_lead_on=None), "f_lead_on 0.4, this detector's off"),
                        (PerceptionConfig(f_lead_on=0.4, f_lead_slack=0.2),
                         "f_lead_slack 0.0, this detector's 0.2")):
        with pytest.raises(SnapshotError, match=says):
            restore_detector(Detector(PROGRAM, config=other), snap)
    bad = json.loads(json.dumps(snap))
    bad["front"]["tracks"][0][2]["lead_run"] = "x"
    bad["sha256"] = _digest(bad)
    with pytest.raises(SnapshotError, match="lead_run: a time"):
        restore_detector(Detector(PROGRAM, config=lead), bad)
    restore_detector(Detector(PROGRAM, config=lead), snap)
