"""A scripted two-person scene run through the robot-level machine (``ioi demo``).

The script is data: a list of scenes, each giving for a stretch of time what
each person does. Frames come at 10 Hz. It exercises both paths of the paper
and the situations of its experiment (Section V-A) at the level of the
machine's inputs: talking to each other (speech without a frontal face), a
silent gazer (vision-only IoI), speaking while looking (audio IoI), a glance,
a radio (a sound no person is associated with, so s stays 0 for everyone),
the end of an interaction and a person leaving.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

from .engine import Event, Program
from .robot import FocusEvent, Robot
from .spec import Spec

__all__ = ["SCRIPT", "Scene", "frames", "run_demo"]


@dataclass(frozen=True)
class Scene:
    start: float
    end: float
    note: str
    persons: dict[str, str]  # person -> letters of the true inputs among "sfhe"; absent: not seen


SCRIPT: tuple[Scene, ...] = (
    Scene(0.0, 3.0, "alice and bob chat; bob talks to alice, not to the robot",
          {"alice": "h", "bob": "sh"}),
    Scene(3.0, 8.0, "alice looks at the robot without a word",
          {"alice": "fh", "bob": "h"}),
    Scene(8.0, 8.1, "the robot finishes its dialogue with alice (end of interaction)",
          {"alice": "fhe", "bob": "h"}),
    Scene(8.1, 10.0, "alice looks away", {"alice": "h", "bob": "h"}),
    Scene(10.0, 12.0, "bob turns to the robot and speaks",
          {"alice": "h", "bob": "sfh"}),
    Scene(12.0, 13.0, "alice glances at the robot for one second",
          {"alice": "fh", "bob": "fh"}),
    Scene(13.0, 16.0, "the radio plays; nobody speaks (eq. 1 associates the sound with no one)",
          {"alice": "h", "bob": "fh"}),
    Scene(16.0, 18.0, "bob leaves the room", {"alice": "h"}),
    Scene(18.0, 20.0, "alice is alone and silent", {"alice": "h"}),
)


def frames(script: tuple[Scene, ...] = SCRIPT, *, rate: float = 10.0
           ) -> Iterator[tuple[float, Scene, dict[str, dict[str, bool]]]]:
    """(t, scene, {person: inputs}) for every frame of the script."""
    k = 0
    for scene in script:
        while True:
            t = round(k / rate, 6)
            if t >= scene.end - 1e-9:
                break
            yield t, scene, {p: {c: True for c in letters} for p, letters in scene.persons.items()}
            k += 1


def run_demo(spec: Spec, emit: Callable[[float, Scene | None, Event | FocusEvent | None], None],
             *, rate: float = 10.0) -> list[Event]:
    """Run the script; call ``emit`` for each new scene and each event; return IoI detections."""
    robot = Robot(Program(spec))
    detections: list[Event] = []
    scene_now: Scene | None = None
    for t, scene, frame in frames(rate=rate):
        if scene is not scene_now:
            scene_now = scene
            emit(t, scene, None)
        for ev in robot.step(t, frame):
            emit(t, None, ev)
            if isinstance(ev, Event) and ev.detected:
                detections.append(ev)
    return detections
