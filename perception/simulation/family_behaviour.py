"""The behaviours of the home family (``family.py``): what each person does, scene by scene.

A :class:`Script` fills every person's timeline with :class:`~.family.Seg` pieces (where
they are, where they look, whether they speak) and records the truths (who initiates
interaction, from when to when) and the application's ends of interaction. The behaviour
of each scene is drawn from ``BEHAVIOURS`` by weight; docs/simulation.md describes each.
"""

from __future__ import annotations

import math
import random

from .family import BEHAVIOURS, Point, Seg, World, _polar

__all__ = ["Script"]


class Script:
    def __init__(self, rng: random.Random, world: World) -> None:
        self.rng = rng
        self.world = world
        self.names = [a.name for a in world.agents]
        self.home = {a.name: a.place for a in world.agents}
        self.segs: dict[str, list[Seg]] = {n: [] for n in self.names}
        self.truths: list[tuple[str, float, float, str]] = []
        self.ends: list[tuple[str, float]] = []
        self.scenes: list[tuple[str, float, float, str]] = []
        self.t = 0.0

    # ------------------------------------------------------------------ pieces

    def add(self, who: str, t0: float, t1: float, look: str, arg: object = None,
            speaking: bool = False) -> None:
        if t1 > t0:
            p = self.home[who]
            self.segs[who].append(Seg(t0, t1, p, p, look, arg, speaking))

    def _away(self) -> tuple[float, float]:
        """A look direction at least 35 deg from the robot: (yaw from the line of sight, pitch)."""
        r = self.rng
        return r.choice((-1, 1)) * r.uniform(35.0, 150.0), r.uniform(-20.0, 8.0)

    def idle(self, who: str, t0: float, t1: float) -> None:
        """Looking around, never at the robot: a new direction every 2-5 s (sometimes the
        other person); turning across the robot sweeps the head through frontal."""
        r, t = self.rng, t0
        last: float | None = None
        others = [n for n in self.names if n != who]
        while t < t1:
            end = min(t1, t + r.uniform(2.0, 5.0))
            if others and r.random() < 0.25:
                self.add(who, t, end, "person", r.choice(others))
                last = None
            else:
                yaw, pitch = self._away()
                if last is not None and (last > 0) != (yaw > 0) and r.random() < 0.6:
                    sweep = min(end - t, r.uniform(0.3, 0.8))
                    self.add(who, t, t + sweep, "sweep", (last, yaw))
                    t += sweep
                self.add(who, t, end, "away", (yaw, pitch))
                last = yaw
            t = end

    def speak_facing(self, who: str, t0: float, dur: float) -> float:
        self.add(who, t0, t0 + dur, "robot", speaking=True)
        return t0 + dur

    def engage(self, who: str, start: float, t: float, kind: str) -> float:
        """After an initiation: the interaction (facing the robot, talking in turns, short
        look-aways), then its end, by the application (e) or by looking away. Records the
        truth from ``start`` to the end of the interaction. Returns when the person is free."""
        r = self.rng
        if r.random() < 0.7:
            stop = t + r.uniform(2.0, 8.0)
            while t < stop:
                if r.random() < 0.5:
                    t = self.speak_facing(who, t, min(stop - t, r.uniform(0.8, 2.5)))
                pause = min(stop - t, r.uniform(0.5, 2.0))
                if pause > 0 and r.random() < 0.3:
                    look = min(pause, r.uniform(0.3, 1.2))
                    self.add(who, t, t + look, "away", self._away())
                    self.add(who, t + look, t + pause, "robot")
                else:
                    self.add(who, t, t + pause, "robot")
                t += pause
        else:
            self.add(who, t, t + (hold := r.uniform(0.3, 1.5)), "robot")
            t += hold
        self.truths.append((who, start, t, kind))
        if self.world.app_ends:
            self.ends.append((who, round(t + r.uniform(0.0, 0.5), 3)))
            # a goodbye: the person may keep facing (and speaking) after the end
            linger = r.uniform(0.0, 2.5)
            if r.random() < 0.5 and linger > 0.4:
                say = r.uniform(0.4, min(1.2, linger))
                self.add(who, t, t + say, "robot", speaking=True)
                self.add(who, t + say, t + linger, "robot")
            else:
                self.add(who, t, t + linger, "robot")
            t += linger
        return t

    # ------------------------------------------------------------------ behaviours

    def initiate(self, who: str, t: float, how: str) -> float:
        r = self.rng
        if how == "turn_then_speak":
            lead = r.uniform(0.0, 1.5)
            self.add(who, t, t + lead, "robot")
            end = self.speak_facing(who, t + lead, r.uniform(1.0, 3.0))
            return self.engage(who, t, end, "speak_and_look")
        if how == "speak_then_turn":
            yaw = r.choice((-1, 1)) * r.uniform(30.0, 90.0)
            turn = r.uniform(0.2, 1.0)
            self.add(who, t, t + turn, "away", (yaw, r.uniform(-10.0, 5.0)), speaking=True)
            end = self.speak_facing(who, t + turn, r.uniform(0.8, 2.5))
            return self.engage(who, t, end, "speak_and_look")
        dur = r.uniform(5.0, 9.0)   # a long look
        self.add(who, t, t + dur, "robot")
        return self.engage(who, t, t + dur, "look")

    def scene(self, kind: str) -> None:
        r = self.rng
        t0 = self.t
        main = r.choice(self.names)
        busy = {main}
        if kind in ("turn_then_speak", "speak_then_turn", "long_look"):
            pre = r.uniform(2.0, 5.0)
            self.idle(main, t0, t0 + pre)
            end = self.initiate(main, t0 + pre, kind)
            self.idle(main, end, end := end + r.uniform(1.0, 3.0))
        elif kind == "reinitiate":
            pre = r.uniform(2.0, 4.0)
            self.idle(main, t0, t0 + pre)
            t = self.initiate(main, t0 + pre, r.choice(("turn_then_speak", "long_look")))
            gap = r.uniform(1.5, 6.0)
            self.add(main, t, t + gap, "away", self._away())
            t = self.initiate(main, t + gap, "turn_then_speak" if r.random() < 0.7 else "long_look")
            self.idle(main, t, end := t + r.uniform(1.0, 3.0))
        elif kind == "glance":
            end = t0 + r.uniform(8.0, 14.0)
            t = t0 + r.uniform(1.0, 3.0)
            self.idle(main, t0, t)
            for _ in range(r.randint(1, 3)):
                g = r.uniform(0.3, 2.0)
                if t + g > end - 1.0:
                    break
                self.add(main, t, t + g, "robot")
                nxt = t + g + r.uniform(2.0, 4.0)
                self.idle(main, t + g, min(nxt, end))
                t = nxt
            if t < end:
                self.idle(main, t, end)
        elif kind == "conversation":
            end = self.conversation(main, busy, t0)
        elif kind == "passer_by":
            end = self.passer_by(main, t0)
        else:   # idle
            end = t0 + r.uniform(5.0, 15.0)
            self.idle(main, t0, end)
        for n in self.names:
            if n not in busy:
                self.idle(n, t0, end)
        self.scenes.append((kind, t0, end, main))
        self.t = end

    def conversation(self, main: str, busy: set[str], t0: float) -> float:
        """Two people talk, facing each other (alone: a phone call, facing away); a speaker
        may glance at the robot mid-sentence (0.15 per utterance) or sweep the head through
        frontal (0.3 per utterance)."""
        r = self.rng
        others = [n for n in self.names if n != main]
        partner = r.choice(others) if others else None
        if partner is not None:
            busy.add(partner)
        goal, t = t0 + r.uniform(10.0, 20.0), t0
        speaker, listener = main, partner
        while t < goal:
            utt = r.uniform(1.0, 3.5)
            look, arg = ("person", listener) if listener else ("away", self._away())
            if r.random() < 0.15:
                g0 = t + r.uniform(0.2, max(0.3, utt - 1.0))
                g1 = min(t + utt, g0 + r.uniform(0.3, 1.0))
                self.add(speaker, t, g0, look, arg, speaking=True)
                self.add(speaker, g0, g1, "robot", speaking=True)
                self.add(speaker, g1, t + utt, look, arg, speaking=True)
            elif r.random() < 0.3:
                g0 = t + r.uniform(0.1, max(0.2, utt - 0.8))
                g1 = min(t + utt, g0 + r.uniform(0.3, 0.8))
                side = r.choice((-1, 1))
                self.add(speaker, t, g0, look, arg, speaking=True)
                self.add(speaker, g0, g1, "sweep", (side * r.uniform(40, 90), -side * r.uniform(40, 90)),
                         speaking=True)
                self.add(speaker, g1, t + utt, look, arg, speaking=True)
            else:
                self.add(speaker, t, t + utt, look, arg, speaking=True)
            gap = r.uniform(0.2, 0.8)
            if listener is not None:
                self.add(listener, t, t + utt + gap, "person", speaker)
                self.add(speaker, t + utt, t + utt + gap, "person", listener)
                speaker, listener = listener, speaker
            else:
                self.add(speaker, t + utt, t + utt + gap, "away", self._away())
            t += utt + gap
        return t

    def passer_by(self, who: str, t0: float) -> float:
        """``who`` gets up, leaves the camera's view, crosses it in front of the robot (facing
        the robot for a moment, probability 0.6), leaves it on the other side and comes
        back to their place. Out of view they are not tracked, and back they get a new id."""
        r, w = self.rng, self.world
        home = self.home[who]
        z = home[2]
        side = r.choice((-1, 1))
        a = _polar(r.uniform(1.8, 3.5), side * (w.half_fov_deg + r.uniform(8.0, 25.0)), z)
        b = _polar(r.uniform(1.8, 3.5), -side * (w.half_fov_deg + r.uniform(8.0, 25.0)), z)
        mid = _polar(r.uniform(1.0, 2.5), r.uniform(-10.0, 10.0), z)
        speed = r.uniform(0.8, 1.3)
        t = t0 + r.uniform(0.5, 2.0)
        self.idle(who, t0, t)
        for p0, p1 in ((home, a), (a, mid), (mid, b), (b, home)):
            dur = math.dist(p0[:2], p1[:2]) / speed
            if p0 == a and r.random() < 0.6:   # facing the robot while approaching
                look = min(dur, r.uniform(0.8, 2.5))
                self.segs[who].append(Seg(t, t + dur - look, p0, _lerp(p0, p1, 1 - look / dur), "ahead"))
                self.segs[who].append(Seg(t + dur - look, t + dur, _lerp(p0, p1, 1 - look / dur), p1,
                                          "robot"))
            else:
                self.segs[who].append(Seg(t, t + dur, p0, p1, "ahead"))
            t += dur
            if p1 == a:   # out of view for a while
                wait = r.uniform(1.0, 4.0)
                self.segs[who].append(Seg(t, t + wait, a, a, "away", (90.0, 0.0)))
                t += wait
        end = t + r.uniform(1.0, 3.0)
        self.idle(who, t, end)
        return end

    def run(self) -> None:
        r = self.rng
        kinds, weights = list(BEHAVIOURS), list(BEHAVIOURS.values())
        for n in self.names:
            self.idle(n, 0.0, 2.0)
        self.t = 2.0
        while self.t < self.world.duration - 20.0:
            self.scene(r.choices(kinds, weights)[0])
        end = max(self.world.duration, self.t + 2.0)
        for n in self.names:
            self.idle(n, self.t, end)
        self.scenes.append(("idle", self.t, end, self.names[0]))
        self.t = end


def _lerp(p0: Point, p1: Point, f: float) -> Point:
    return (p0[0] + (p1[0] - p0[0]) * f, p0[1] + (p1[1] - p0[1]) * f, p0[2] + (p1[2] - p0[2]) * f)

