"""The runtimes' ``ioi`` subcommands: ``ioi ros1`` and ``ioi ros2`` (the node), ``ioi
ros1-replay`` and ``ioi ros2-replay`` (a trace played as a robot's topics). Registered by
``ioi_fsm.cli`` by module name; rospy and cyclonedds are imported only when one runs."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
import time
from typing import Any

__all__ = ["register", "node_options"]

EPILOG = {"ros1": """\
next to a robot's ROS4HRI stack (its master at ROS_MASTER_URI):
  ioi ros1                                   # defaults: base_link, ROS4HRI in, engagement out
  ioi ros1 --settings robot.yaml             # perception, spec and node: options in one file
  ioi ros1 /humans/persons/tracked:=/my/persons   # ROS remappings, as for any node
  rostopic echo /ioi/events                  # what it decided, as JSON

replaying a bag (its clock):  rosparam set /use_sim_time true; ioi ros1 & rosbag play --clock run.bag
(docs/ros.md)""", "ros2": """\
next to a ROS 2 robot's ROS4HRI stack (the DDS domain ROS_DOMAIN_ID, CYCLONEDDS_URI's discovery):
  ioi ros2                                   # defaults: base_link, ROS4HRI in, engagement out
  ioi ros2 --loopback                        # this machine only: 127.0.0.1, no multicast
  ros2 topic echo /ioi/events                # what it decided, as JSON
(docs/ros.md)"""}

DESCRIPTION = ("Subscribe to the ROS4HRI topics (/humans/persons/tracked, the persons' face_id and voice_id, "
               "TF face_<id> and voice_<id> frames, the voices' is_speaking) and HARK's HarkSource, run the "
               "IoI detector on the messages' stamps, and publish /humans/persons/<id>/engagement_status, an "
               "ENGAGE_WITH intent on /intents per IoI, /ioi/state, /ioi/events (JSON) and "
               "/ioi/diagnostics. {how} Ctrl-C stops it (exit 130).")


def register(sub: Any) -> None:
    for runtime in ("ros1", "ros2"):
        _node_parser(sub, runtime)
        _replay_parser(sub, runtime)


def _node_parser(sub: Any, runtime: str) -> None:
    from ioi_fsm.perception.commands.common import settings_option
    from ioi_fsm.perception.commands.perceive import point_arg
    how = ("With no arguments it runs with the defaults against ROS_MASTER_URI (rospy)." if runtime == "ros1"
           else "It speaks DDS directly (cyclonedds, no rclpy): ROS 2's topic names, types and CDR.")
    p = sub.add_parser(runtime, help=f"run the detector as a ROS {runtime[-1]} node (ROS4HRI in, engagement "
                       "out)",
                       description=textwrap.fill(DESCRIPTION.format(how=how), 78), epilog=EPILOG[runtime],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    if runtime == "ros1":
        p.add_argument("remap", nargs="*", metavar="FROM:=TO",
                       help="ROS remappings (/humans/persons/tracked:=/my/persons, __name:=other, "
                            "__ns:=/robot), as for any ROS node; node options go in --settings")
    p.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    settings_option(p)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a perception setting over the settings file's (docs/perception.md)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter")
    p.add_argument("--robot-frame", default=None, metavar="FRAME",
                   help="the robot's TF frame, REP 103 axes (default base_link)")
    p.add_argument("--target", type=point_arg, default=None, metavar="X,Y,Z",
                   help="where people look when they look at the robot, robot frame (m; default 0,0,1.2)")
    p.add_argument("--hark-topic", default=None, metavar="TOPIC",
                   help="HARK's localized sources (hark_msgs/HarkSource; default /HarkSource)")
    p.add_argument("--name", default="ioi", help="the node's name (default ioi)")
    p.add_argument("--duration", type=_seconds, default=None, metavar="S",
                   help="stop after S seconds of wall time (default: until Ctrl-C or the middleware stops)")
    if runtime == "ros1":
        p.add_argument("--wait-master", type=_seconds, default=10.0, metavar="S",
                       help="wait at most S seconds for the ROS master (default 10)")
    else:
        p.add_argument("--loopback", action="store_true",
                       help="keep DDS on 127.0.0.1 without multicast (this machine only)")
    p.add_argument("--snapshot", default=None, metavar="FILE",
                   help="save the detector's state to FILE every snapshot_s (and when idle or stopping), "
                        "and start from it when it exists: a restarted node goes on where it was")
    p.add_argument("--settings-check", action="store_true",
                   help="print the node options and exit (checks --settings and the options)")
    p.set_defaults(func=run_node, runtime=runtime)


def _replay_parser(sub: Any, runtime: str) -> None:
    from ioi_fsm.perception.commands.perceive import point_arg
    text = ("Publish a trace's frames as a robot's ROS4HRI stack would (tracked persons, their face_id, "
            "face_<id> TF frames in the robot frame, HARK's HarkSource for the sounds), paced at --speed "
            "times the trace's rate: to try the node, or any ROS4HRI consumer, without a robot "
            "(docs/ros.md).")
    r = sub.add_parser(f"{runtime}-replay", help=f"play an ioi-trace to ROS {runtime[-1]} as ROS4HRI and "
                       "HARK topics", description=textwrap.fill(text, 78))
    r.add_argument("trace", help="the frames (an ioi-trace, or any format ioi eval reads)")
    r.add_argument("--format", default=None, metavar="NAME", help="the trace's format (default: by suffix)")
    r.add_argument("--speed", type=_seconds, default=1.0,
                   help="times the trace's rate (default 1; 0: as fast as the messages go)")
    if runtime == "ros1":
        r.add_argument("--clock", action="store_true",
                       help="also publish /clock (for nodes run with /use_sim_time true)")
    else:
        r.add_argument("--loopback", action="store_true",
                       help="keep DDS on 127.0.0.1 without multicast (this machine only)")
    r.add_argument("--offset", type=_seconds, default=None, metavar="S",
                   help="add S seconds to every stamp (default 0, or what makes the first stamp 1 s: "
                        "ROS reads a zero stamp as unset)")
    r.add_argument("--robot-frame", default="base_link", metavar="FRAME",
                   help="the TF parent (default base_link)")
    r.add_argument("--target", type=point_arg, default=(0.0, 0.0, 1.2), metavar="X,Y,Z",
                   help="where a person looks when facing the robot, robot frame (m; default 0,0,1.2)")
    r.add_argument("--wait", type=_seconds, default=10.0, metavar="S",
                   help="wait at most S seconds for a subscriber to the tracked persons (default 10; "
                        "0: none)")
    r.add_argument("--subscribers", type=_count, default=1, metavar="N",
                   help="a new person's frame waits until N nodes have its face_id (default 1; 0: never)")
    if runtime == "ros1":
        r.add_argument("--name", default="ioi_replay", help="the node's name (default ioi_replay)")
        r.add_argument("--wait-master", type=_seconds, default=10.0, metavar="S",
                       help="wait at most S seconds for the ROS master (default 10)")
    r.set_defaults(func=run_replay, runtime=runtime)


def _seconds(text: str) -> float:
    from ioi_fsm.perception.commands.common import real
    return float(real(low=0.0)(text))


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a whole number >= 0")
    return n


def node_options(args: argparse.Namespace) -> Any:
    """The node options: the defaults, the ``--settings`` file's ``node:`` section, then the
    command line's."""
    from ioi_fsm.perception.commands.common import settings_file

    from .ros_options import NodeOptions
    opts = NodeOptions()
    file = settings_file(args)
    if file is not None and file.node:
        opts = opts.with_text(dict(file.node.items()), source=file.source or "--settings")
    line: dict[str, tuple[str, int | None]] = {}
    for name in ("robot_frame", "hark_topic"):
        if getattr(args, name) is not None:
            line[name] = (getattr(args, name), None)
    if args.target is not None:
        line["target"] = (",".join(str(v) for v in args.target), None)
    return opts.with_text(line, source="the command line") if line else opts


def _master_online(uri: str, wait: float) -> bool:
    import rosgraph

    from .ros_options import RuntimeUnavailable
    end = time.monotonic() + wait
    while True:
        try:
            online = rosgraph.is_master_online(uri)
        except ValueError as exc:           # not a URI rospy can use
            raise RuntimeUnavailable(f"ROS_MASTER_URI={uri!r} is not a master's address ({exc}); "
                                     "expected http://HOST:PORT") from None
        if online:
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.2)


def _ros1(name: str, wait: float, argv: list[str]) -> Any:
    """rospy, with this process a node called ``name`` (the master reached within ``wait``)."""
    from .ros1_node import import_rospy
    from .ros_options import RuntimeUnavailable
    rospy = import_rospy()
    uri = os.environ.get("ROS_MASTER_URI", "http://localhost:11311")
    if not _master_online(uri, wait):
        raise RuntimeUnavailable(f"no ROS master at {uri} (ROS_MASTER_URI) after {wait:g} s: "
                                 "start roscore, or point ROS_MASTER_URI at the robot's")
    rospy.init_node(name, argv=[sys.argv[0], *argv], anonymous=False, disable_signals=True)
    return rospy


def run_node(args: argparse.Namespace) -> int:
    from ioi_fsm import Program
    from ioi_fsm.cli import UsageError
    from ioi_fsm.perception.commands.common import settings, spec_of
    from ioi_fsm.perception.detectors.detector import Detector
    name = f"ioi {args.runtime}"
    _check_remaps(getattr(args, "remap", []), name)
    if not _valid_id(args.name):
        raise UsageError(f"--name {args.name!r}: a node's name is a letter, then letters, digits and _")
    opts = node_options(args)
    spec = spec_of(args)
    cfg = settings(args.set, args)
    program = Program(spec)

    def make() -> Any:
        return Detector(program, config=cfg)
    make()                                 # the settings are checked before the middleware is touched
    _check_snapshot(args.snapshot, make)
    domain = _domain_id() if args.runtime == "ros2" else 0
    if args.settings_check:
        from dataclasses import asdict

        from ioi_fsm.cli import print_json
        print_json({"spec": spec.name, "node": asdict(opts), "snapshot": args.snapshot}, indent=2)
        return 0

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)
    stop = {"now": False}
    _interrupt_on_signals()
    if args.runtime == "ros1":
        from .ros1_node import make_node as make_ros1
        rospy = _ros1(args.name, args.wait_master, args.remap)
        node, transport = make_ros1(make, rospy=rospy, options=opts, log=log, name=name,
                                    snapshot=args.snapshot)
        where = f"node {rospy.get_name()} on {os.environ.get('ROS_MASTER_URI', 'http://localhost:11311')}"

        def halt() -> None:
            rospy.signal_shutdown("stop")

        def spin() -> None:
            transport.spin(node, duration=args.duration)
    else:
        from .ros2_node import loopback_config
        from .ros2_node import make_node as make_ros2
        if args.loopback:
            loopback_config()
        node, transport2 = make_ros2(make, options=opts, log=log, name=name, snapshot=args.snapshot,
                                     domain_id=domain)
        where = f"DDS domain {domain}"
        where += ", loopback" if args.loopback else ""

        def halt() -> None:
            stop["now"] = True

        def spin() -> None:
            transport2.spin(node, duration=args.duration, stop=lambda: stop["now"])

    _stop_on_signals(halt)
    log(f"{name}: {where}, robot frame {opts.robot_frame}")
    interrupted = False
    try:
        spin()
    except KeyboardInterrupt:
        interrupted = True
        node.finish()
    finally:
        halt()
    d = node.diagnostics()
    notes = [f"{d[k]} {k}" for k in ("late", "malformed", "resets", "queue_dropped", "dds_lost", "unplaced",
                                      "bad_ids", "hark_unplaced", "voice_unplaced", "detector_errors",
                                      "snapshot_failures") if d.get(k)]
    log(f"{name}: {d['frames']} frames, {d['events']} events" + "".join(f"; {n}" for n in notes))
    return 130 if interrupted else 0


def _valid_id(text: str) -> bool:
    from .ros4hri_node import valid_id  # (lazily: the node's module loads perception)
    return valid_id(text)


def _check_remaps(items: list[str], name: str) -> None:
    from ioi_fsm.cli import UsageError
    for item in items:
        left, sep, right = item.partition(":=")
        if not sep or not left or not right or ":=" in right:
            raise UsageError(f"{item!r}: {name} takes no files; a remapping is FROM:=TO")
        if left.startswith("_") and not left.startswith("__"):
            raise UsageError(f"{item!r}: private parameters are not read; node options go in the "
                             "--settings file's node: section (docs/ros.md)")


def _check_snapshot(path: str | None, make: Any) -> None:
    """A --snapshot FILE that cannot serve, refused before the middleware is touched: its
    folder must exist and be writable, and a snapshot already there must fit this detector
    (restored into a throwaway one, with every check the node makes)."""
    if path is None:
        return
    from pathlib import Path

    from ioi_fsm.cli import UsageError

    from .ros4hri_node import restore_node_snapshot
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"--snapshot {path}: is a folder; give the snapshot file")
    if not p.parent.is_dir():
        raise UsageError(f"--snapshot {path}: the folder {p.parent} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise UsageError(f"--snapshot {path}: the folder {p.parent} is not writable")
    if p.exists() or p.is_symlink():
        restore_node_snapshot(p, make())


def _domain_id() -> int:
    """ROS 2's ROS_DOMAIN_ID (default 0), checked: DDS takes 0 to 232."""
    from ioi_fsm.cli import UsageError
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > 232:
        raise UsageError(f"ROS_DOMAIN_ID={text!r}: a whole number from 0 to 232 (ROS 2 uses 0-101)")
    return int(text)


def _stop_on_signals(halt: Any) -> None:
    """SIGTERM (a launcher) and SIGHUP (the terminal closed) stop the node as the middleware
    stopping would; SIGINT is Ctrl-C even when a script started the node in the background."""
    def on_term(_signum: int, _frame: Any) -> None:
        halt()
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGHUP, on_term)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _interrupt_on_signals() -> None:
    """Before the node runs (waiting for the master): SIGTERM and SIGHUP end the wait as
    Ctrl-C does (a message, exit 130)."""
    def on_term(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGHUP, on_term)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def run_replay(args: argparse.Namespace) -> int:
    from ioi_fsm.cli import UsageError
    from ioi_fsm.perception.commands.common import load_plugins
    from ioi_fsm.perception.io.sources import open_source

    from .ros_options import NodeOptions
    name = f"ioi {args.runtime}-replay"
    NodeOptions().with_text({"robot_frame": (args.robot_frame, None)}, source="--robot-frame")
    if args.runtime == "ros1" and not _valid_id(args.name):
        raise UsageError(f"--name {args.name!r}: a node's name is a letter, then letters, digits and _")
    load_plugins()
    frames = list(open_source(args.trace, format=args.format))       # read whole: errors before ROS
    offset = args.offset
    if offset is None:
        offset = 0.0 if not frames or frames[0][0] > 0 else 1.0 - frames[0][0]
        if offset:
            print(f"{name}: stamps are the trace's times + {offset:g} s (a zero stamp is unset in ROS)",
                  file=sys.stderr)
    if args.runtime == "ros1":
        from .ros1_replay import Ros1Replay
        _interrupt_on_signals()
        rospy = _ros1(args.name, args.wait_master, [])
        replay: Any = Ros1Replay(rospy, robot_frame=args.robot_frame, target=args.target, clock=args.clock,
                                 subscribers=args.subscribers)
        options: dict[str, Any] = {}
    else:
        from .ros2_node import Ros2Replay, loopback_config
        domain = _domain_id()
        _interrupt_on_signals()
        if args.loopback:
            loopback_config()
        replay = Ros2Replay(robot_frame=args.robot_frame, target=args.target, domain_id=domain)
        options = {"readers": args.subscribers}
    if args.wait > 0 and not replay.wait_for(1, args.wait):
        print(f"{name}: nobody subscribed to /humans/persons/tracked in {args.wait:g} s; playing anyway",
              file=sys.stderr)
    interrupted = False
    try:
        n = replay.play(frames, speed=args.speed, offset=offset, **options)
    except KeyboardInterrupt:
        interrupted, n = True, replay.frames
    time.sleep(0.3)                                   # the last messages leave
    if args.runtime == "ros1":
        rospy.signal_shutdown("done")
    print(f"{name}: {n} frames published", file=sys.stderr)
    return 130 if interrupted else 0
