"""The batch evaluation path gives the online detector's detections, exactly: on simulated
traces of both worlds at every noise level, under many settings and both specs, and on random
traces (hypothesis) built to hit the corners: people leaving and coming back (a forgotten
track begins again), sounds between two people, faces as flags and as poses with and
without pitch, the application's e, and irregular times."""

from __future__ import annotations

import pytest

pytest.importorskip("numba")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ioi_fsm import Program  # noqa: E402
from ioi_fsm.perception.detectors.detector import Detector  # noqa: E402
from ioi_fsm.perception.evaluation.batch import detect, pack  # noqa: E402
from ioi_fsm.perception.frame import Person, Sound  # noqa: E402
from ioi_fsm.perception.frontend.config import PerceptionConfig  # noqa: E402
from ioi_fsm.perception.runner import Runner  # noqa: E402
from ioi_fsm.perception.simulation.family import make_family  # noqa: E402
from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_session  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402

CONFIGS = [PerceptionConfig(), PerceptionConfig.paper(),
           PerceptionConfig(metric="cosine", f_on=0.2, s_on=0.3, h_off=0.0, f_off=0.0),
           PerceptionConfig(delta_l_deg=8.0, yaw_max_deg=10.0, pitch_max_deg=15.0, s_off=1.2, h_on=0.3),
           PerceptionConfig(h_off=1.5, f_on=0.6, s_on=0.0, s_off=0.2),
           PerceptionConfig(min_speech_prob=0.5, s_on=0.0),
           PerceptionConfig(pose_tau_s=0.2, gaze_target="nearest"),
           PerceptionConfig(pose_tau_s=0.5, yaw_max_deg=15.0, f_off=0.0),
           PerceptionConfig(gaze_target="nearest", yaw_max_deg=30.0, address_hold_s=0.0),
           PerceptionConfig(address_hold_s=1.0, gaze_target="limits", pose_tau_s=0.0),
           PerceptionConfig(f_on=0.8, f_gap=0.2, s_gap=0.1),
           PerceptionConfig(f_on=0.3, f_gap=0.3, s_on=0.2, s_gap=0.2, f_off=0.0, h_on=0.2),
           PerceptionConfig(f_lead_on=0.3),
           PerceptionConfig(f_lead_on=0.2, f_lead_slack=0.2),
           PerceptionConfig(f_lead_on=0.0, f_gap=0.0, s_gap=0.0, s_on=0.0, f_on=0.6)]


class _Frames:
    def __init__(self, frames: list) -> None:
        self.frames = frames

    def __iter__(self):
        return iter(self.frames)


def _both(frames: list, program: Program, cfg: PerceptionConfig) -> tuple[list, list]:
    det = Detector(program, config=cfg)
    online = Runner().run(_Frames(frames), [det]).detections[0]
    batch = detect(pack(frames), program, det.layout)
    key = lambda d: (d.t, d.person, d.path)  # noqa: E731
    return sorted(online, key=key), sorted(batch, key=key)


@pytest.mark.parametrize("level", ["none", "low", "mid", "high"])
def test_the_home_family(level: str) -> None:
    programs = [Program(builtin_spec(s, params=p)) for s in ("ioi", "av_ioi")
                for p in ({}, {"delta_away": 1.0, "delta_v": 0.5})]
    seen = 0
    for ep in make_family(11, episodes=3, level=level):
        frames = list(ep.frames())
        for program in programs:
            for cfg in CONFIGS:
                online, batch = _both(frames, program, cfg)
                assert online == batch
                seen += len(online)
    assert seen > 50   # the comparison is about something


def test_the_paper_room() -> None:
    seen = 0
    for noise in ("none", "paper", "high"):
        frames = list(make_session(3, sensors=NOISE_LEVELS[noise]).frames())
        for cfg in CONFIGS[:3]:
            online, batch = _both(frames, Program(builtin_spec("ioi")), cfg)
            assert online == batch
            seen += len(online)
    assert seen > 10


_ids = st.sampled_from(["a", "b", "c"])
_face = st.one_of(st.just({}), st.booleans().map(lambda b: {"frontal": b}),
                  st.builds(lambda y, p: {"yaw_deg": y, "pitch_deg": p},
                            st.floats(-40, 40), st.one_of(st.none(), st.floats(-40, 40))))
_person = st.tuples(_ids, st.floats(-0.5, 4.0), st.floats(-3.0, 3.0), st.floats(0.0, 2.0), _face)
_speech = st.one_of(st.none(), st.sampled_from([0.0, 0.2, 0.5, 0.9, 1.0]))
_sound = st.one_of(st.builds(lambda a, p: Sound(azimuth_deg=a, speech_prob=p), st.floats(-180, 180), _speech),
                   st.builds(lambda a, e, p: Sound(azimuth_deg=a, elevation_deg=e, speech_prob=p),
                             st.floats(-180, 180), st.floats(-60, 60), _speech))
_frame = st.tuples(st.sampled_from([0.02, 0.05, 0.1, 0.1, 0.1, 0.3, 1.0]), st.lists(_person, max_size=3),
                   st.lists(_sound, max_size=2), st.lists(_ids, max_size=1))


@settings(max_examples=150, deadline=None)
@given(st.lists(_frame, min_size=1, max_size=120), st.sampled_from(range(len(CONFIGS))),
       st.sampled_from(["ioi", "av_ioi"]))
def test_random_traces(raw: list, k: int, spec: str) -> None:
    frames = []
    t = 0.0
    for dt, persons, sounds, ended in raw:
        t = round(t + dt, 6)
        seen: dict[str, Person] = {}
        for pid, x, y, z, face in persons:
            seen.setdefault(pid, Person(pid, (x, y, z), **face))
        given = {"e": ended} if ended else None
        frames.append((t, list(seen.values()), sounds) if given is None
                      else (t, list(seen.values()), sounds, given))
    online, batch = _both(frames, Program(builtin_spec(spec)), CONFIGS[k])
    assert online == batch


def test_conditioned_poses_are_kept_for_the_last_settings_only() -> None:
    """``Packed.poses`` keeps the conditioned arrays of the CONDITIONED_KEPT settings used last
    (a search's memory stays bounded), and a setting dropped and asked again gives the same
    arrays as the first time."""
    import numpy as np

    from ioi_fsm.perception.evaluation.batch import CONDITIONED_KEPT
    ep = make_family(3, episodes=1, level="mid")[0]
    packed = pack(list(ep.frames()))
    first = packed.poses(0.1, True)
    for k in range(CONDITIONED_KEPT + 3):
        packed.poses(0.2 + 0.05 * k, bool(k % 2))
        assert len(packed.conditioned) <= CONDITIONED_KEPT
    assert (0.1, True, 0.0, 0.0) not in packed.conditioned          # the oldest went first
    again = packed.poses(0.1, True)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(first, again))
    assert packed.poses(0.1, True)[0] is again[0]                   # and is now kept
