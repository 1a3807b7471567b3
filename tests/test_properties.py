"""Property tests: a hypothesis state machine drives the engine with macro rules (hold an
observation for n frames, drop frames, end the interaction) so that deep timer states are
reached, and checks the spec's invariants after every frame with the run-time monitor."""

from __future__ import annotations

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from conftest import SPECS
from ioi_fsm import Machine, Program, Robot, load_spec
from ioi_fsm.monitor import Monitor

DT = 0.125
SPEC_FILES = {"ioi": load_spec(SPECS / "ioi.yaml"), "av_ioi": load_spec(SPECS / "av_ioi.yaml")}
PROGRAMS = {k: Program(v) for k, v in SPEC_FILES.items()}
inputs = st.integers(0, 15)


class EngineMachine(RuleBasedStateMachine):
    """Random long runs of one person's machine, at 8 Hz with optional dropped frames."""

    @initialize(which=st.sampled_from(sorted(PROGRAMS)))
    def start(self, which: str) -> None:
        self.program = PROGRAMS[which]
        self.machine = Machine(self.program, person="p", t=0.0)
        self.monitor = Monitor(self.program, dt=DT)
        self.k = 0
        self.log: list[tuple[float, int]] = []
        self.events: list = []
        self.violations: list[str] = []

    def frame(self, bits: int) -> None:
        t = self.k * DT
        events, bad = self.monitor.step(self.machine, t, bits)
        self.log.append((t, bits))
        self.events.extend(events)
        self.violations.extend(bad)
        self.k += 1

    @rule(bits=inputs, n=st.integers(1, 60))
    def hold(self, bits: int, n: int) -> None:
        """Keep one observation for n frames (reaches the 2-4 s timer thresholds)."""
        for _ in range(n):
            self.frame(bits)

    @rule(bits=inputs, gap=st.integers(2, 40))
    def dropped_frames(self, bits: int, gap: int) -> None:
        """Time jumps: no frames for a while, then one."""
        self.k += gap - 1
        self.frame(bits)

    @rule(n=st.integers(1, 40))
    def look_and_talk(self, n: int) -> None:
        """A scripted macro: look at the robot for n frames, then speak while looking."""
        for _ in range(n):
            self.frame(0b0110)
        self.frame(0b0111)

    @precondition(lambda self: self.machine.in_goal)
    @rule()
    def end_interaction(self) -> None:
        self.frame(self.machine.bits | 0b1000)

    @invariant()
    def spec_invariants_hold(self) -> None:
        assert not self.violations, self.violations

    @invariant()
    def snapshot_round_trips(self) -> None:
        data = json.loads(json.dumps(self.machine.snapshot()))
        assert Machine.restore(self.program, data).value() == self.machine.value()

    @invariant()
    def detections_need_a_face(self) -> None:
        for e in self.events:
            if e.detected:
                assert e.inputs["f"] and e.inputs["h"]

    def teardown(self) -> None:
        if not hasattr(self, "log"):
            return
        # online equals batch: replaying the whole log on a fresh machine gives the same run
        fresh = Machine(self.program, person="p", t=0.0)
        replayed = [e for t, bits in self.log for e in fresh.step(t, bits)]
        assert replayed == self.events
        assert fresh.value() == self.machine.value()


TestEngineMachine = EngineMachine.TestCase
TestEngineMachine.settings = settings(max_examples=150, stateful_step_count=30,
                                      suppress_health_check=[HealthCheck.too_slow], deadline=None)


frames_strategy = st.lists(st.dictionaries(st.sampled_from(["a", "b", "c", "d"]), inputs,
                                           max_size=4), min_size=1, max_size=120)


@settings(max_examples=60, deadline=None)
@given(frames_strategy, st.integers(1, 119))
def test_robot_snapshot_mid_run_continues_identically(frames, cut) -> None:
    prog = PROGRAMS["ioi"]
    a = Robot(prog)
    out_a = [a.step(k * DT, f) for k, f in enumerate(frames)]
    b = Robot(prog)
    out_b = []
    for k, f in enumerate(frames):
        if k == min(cut, len(frames) - 1):
            b = Robot.restore(prog, json.loads(json.dumps(b.snapshot())))
        out_b.append(b.step(k * DT, f))
    assert out_a == out_b


@settings(max_examples=60, deadline=None)
@given(frames_strategy)
def test_robot_focus_is_always_someone_in_ioi(frames) -> None:
    prog = PROGRAMS["ioi"]
    r = Robot(prog)
    for k, f in enumerate(frames):
        r.step(k * DT, f)
        if r.focus is not None:
            assert r.persons[r.focus] == "ioi"
        elif any(s == "ioi" for s in r.persons.values()):
            raise AssertionError("someone is in IoI but the robot attends to nobody")
        assert set(r.persons) >= set(f)
        assert all(s != "monitoring" or p in f for p, s in r.persons.items())


def test_macro_rules_reach_every_transition() -> None:
    """The macro rules are what make deep timer states reachable: a seeded random walk over
    the same rules fires every transition that can fire at all (speech_lost cannot: with
    delta_v = 0 vocal attention never outlasts its frame)."""
    import random
    rng = random.Random(0)
    fired: set[str] = set()
    for _ in range(40):
        sm = EngineMachine()
        sm.start("ioi")
        for _ in range(30):
            r = rng.random()
            if r < 0.5:
                sm.hold(rng.randrange(16), rng.randint(1, 60))
            elif r < 0.65:
                sm.dropped_frames(rng.randrange(16), rng.randint(2, 40))
            elif r < 0.9:
                sm.look_and_talk(rng.randint(1, 40))
            elif sm.machine.in_goal:
                sm.end_interaction()
        sm.spec_invariants_hold()
        sm.teardown()
        fired |= {e.transition for e in sm.events}
    every = {t.name for t in SPEC_FILES["ioi"].transitions}
    assert fired == every - {"speech_lost"}


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(PROGRAMS)),
       st.lists(st.tuples(st.sampled_from([0.0, 0.01, 0.1, 0.3, 1 / 3, 0.7, 1.0, 1.9999999, 2.0]),
                          inputs, st.integers(1, 50)), min_size=1, max_size=25),
       st.floats(0, 2e9))
def test_quiet_fast_path_changes_nothing(which, segments, origin) -> None:
    """A step skipped before the machine's deadline (same inputs, no comparison can change)
    gives what a full step gives: checked against the same machine forced to step fully,
    with timestamps accumulated in floats (rounding near thresholds) and epoch-sized origins."""
    prog = PROGRAMS[which]
    fast, full = Machine(prog), Machine(prog)
    t = origin
    for gap, bits, n in segments:
        for _ in range(n):
            t += gap
            full.quiet = -float("inf")
            assert fast.step(t, bits) == full.step(t, bits)
            assert fast.value() == full.value()


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(PROGRAMS)),
       st.lists(st.tuples(st.sampled_from([0.0, 0.01, 0.1, 1 / 3, 0.7, 1.9999999, 2.0]),
                          st.dictionaries(st.sampled_from(["a", "b", "c"]), inputs, max_size=3),
                          st.integers(1, 40)), min_size=1, max_size=20),
       st.floats(0, 2e9))
def test_robot_quiet_shortcut_changes_nothing(which, segments, origin) -> None:
    """The robot's shortcut (the same frame again before every machine's quiet time) gives
    what stepping every machine gives: the same events, states, focus, machine times and
    snapshots, against a robot forced to step fully."""
    prog = PROGRAMS[which]
    fast, full = Robot(prog), Robot(prog)
    t = origin
    skipped = 0
    for gap, frame, n in segments:
        for _ in range(n):
            t += gap
            full._quiet = -float("inf")
            skipped += t < fast._quiet and frame == fast._last
            assert fast.step(t, dict(frame)) == full.step(t, dict(frame))
            assert (fast.persons, fast.focus, fast.state) == (full.persons, full.focus, full.state)
        assert fast.snapshot() == full.snapshot()
        assert all(fast.machine(p).t == full.machine(p).t == t for p in full.persons)
