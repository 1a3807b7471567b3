"""``ioi import``: a recording in another format (ODAS, HARK) as an ioi-trace."""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path
from typing import Any

from ioi_fsm.cli import path_arg, print_json

from .common import load_plugins, real, refuse_inputs
from .interrupts import WholeLines
from .perceive import point_arg

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("import", help="convert an ODAS, HARK or Azure Kinect recording to an ioi-trace",
                       description="Read a recording of another system (odas: ODAS's SSL or SST JSON "
                       "stream; hark: HarkSource messages as rostopic echo writes them; kinect: Azure "
                       "Kinect Body Tracking JSON) and write it as an ioi-trace (sounds, or persons), to "
                       "merge with the other half (ioi merge). Every command that reads frames also "
                       "reads these with --format NAME (docs/importers.md).")
    p.add_argument("format", choices=("rosbag", "odas", "hark", "kinect"), help="the recording's format")
    p.add_argument("file", type=path_arg, help="the recording (odas: or tcp://HOST:PORT, to listen for "
                   "ODAS's socket sink)")
    p.add_argument("-o", "--output", metavar="FILE", help="ioi-trace to write (default: standard output)")
    p.add_argument("--yaw-deg", type=real(), default=None,
                   help="the array's mounting yaw in the robot frame (degrees)")
    p.add_argument("--rate-hz", type=real(above=0.0), default=None,
                   help="odas: its frames per second (the hop: 128 samples at 16 kHz, 125)")
    p.add_argument("--min-activity", type=real(low=0.0), default=None,
                   help="odas SST: the least activity of a source to keep (default 0.5)")
    p.add_argument("--min-energy", type=real(low=0.0), default=None,
                   help="odas SSL: the least energy of a potential to keep (default 0.5)")
    p.add_argument("--relative", action="store_true",
                   help="hark: times from the first message (default: the messages' own stamps)")
    p.add_argument("--camera-pose", default=None, metavar="POSE",
                   help="kinect: the depth camera on the robot, x,y,z[,roll,pitch,yaw] (as ioi perceive; "
                   "default 0,0,1.2)")
    p.add_argument("--robot-frame", default=None, metavar="FRAME",
                   help="rosbag: the TF frame that is the robot frame (default base_link)")
    p.add_argument("--hark-bearings", action="store_true",
                   help="rosbag: HARK's sources as bearings only (an array that has no elevation: its "
                        "elevation 0 would put every sound at the array's height)")
    p.add_argument("--target", type=point_arg, default=None, metavar="X,Y,Z",
                   help="rosbag, kinect: where people look when they look at the robot, robot frame (m)")
    p.add_argument("--skip-bad-lines", action="store_true",
                   help="skip malformed records (the count is reported) instead of stopping")
    p.add_argument("--json", action="store_true", help="with -o: print a JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ioi_fsm.cli import UsageError

    from ..io.sources import open_source
    from ..io.trace import TraceWriter
    load_plugins()
    if args.json and args.output in (None, "-"):
        raise UsageError("--json prints a summary beside a trace written with -o FILE")
    options: dict[str, Any] = {"yaw_deg": args.yaw_deg or 0.0}
    if args.format == "odas":
        options.update(rate_hz=args.rate_hz or 125.0,
                       min_activity=0.5 if args.min_activity is None else args.min_activity,
                       min_energy=0.5 if args.min_energy is None else args.min_energy)
    elif args.format == "hark" and args.relative:
        options["relative"] = True
    if args.format != "odas" and (args.rate_hz, args.min_activity, args.min_energy) != (None, None, None):
        raise UsageError("--rate-hz, --min-activity and --min-energy are odas options")
    if args.format == "odas" and args.relative:
        raise UsageError("--relative is a hark option (odas times are its frame numbers over --rate-hz)")
    target = args.target
    if args.format == "rosbag":
        if args.yaw_deg is not None or args.relative or args.camera_pose is not None:
            raise UsageError("rosbag takes --robot-frame and --target (the bag's TF places everything)")
        options = {"robot_frame": args.robot_frame or "base_link", "hark_elevation": not args.hark_bearings}
        if target is not None:
            options["target"] = target
    elif args.robot_frame is not None or args.hark_bearings:
        raise UsageError("--robot-frame and --hark-bearings are rosbag options")
    if args.format == "kinect":
        if args.yaw_deg is not None or args.relative:
            raise UsageError("kinect takes --camera-pose (not --yaw-deg or --relative)")
        from ..vision.camera import CameraPose
        options = {"pose": CameraPose.parse(args.camera_pose or "0,0,1.2")}
        if target is not None:
            options["target"] = target
    elif args.camera_pose is not None:
        raise UsageError("--camera-pose is a kinect option")
    if target is not None and args.format not in ("rosbag", "kinect"):
        raise UsageError("--target is a rosbag and kinect option")
    if args.output not in (None, "-"):
        refuse_inputs("-o", args.output, [args.file])
        out_path, in_path = Path(args.output).resolve(), Path(args.file).resolve()
        if Path(args.output).is_dir():
            raise UsageError(f"-o {args.output}: is a folder; give the trace file to write")
        if in_path.is_dir() and in_path in out_path.parents:
            raise UsageError(f"-o {args.output}: is inside the recording's folder {args.file}; an output "
                             "never goes into an input")
    source = open_source(args.file, format=args.format, skip_bad_lines=args.skip_bad_lines, **options)
    out = sys.stdout if args.output in (None, "-") else args.output
    frames = sounds = persons = 0
    it = iter(source)
    first = next(it, None)     # a file that cannot be read at all fails before anything is written
    interrupted = False
    with WholeLines() as guard, TraceWriter(out, meta={"imported_from": str(args.file), **source.meta}) as w:
        try:
            for frame in itertools.chain([first] if first is not None else [], it):
                with guard.writing():   # a Ctrl-C waits for the line and the counts of it
                    w.frame(frame[0], frame[1], frame[2])
                    frames += 1
                    sounds += len(frame[2])
                    persons += len(frame[1])
        except KeyboardInterrupt:
            if not getattr(source, "live", False):
                raise
            interrupted = True          # a live stream: Ctrl-C is its end; what came is kept
            guard.stop()                # a second Ctrl-C must not cut the trace's end short
    skipped = len(source.skipped)
    notes = list(getattr(getattr(source, "source", source), "notes", lambda: [])())
    if skipped:
        notes.insert(0, f"{skipped} malformed records skipped")
    if interrupted:
        notes.append("stopped by Ctrl-C")
    if args.json:
        print_json({"output": str(out), "frames": frames, "sounds": sounds, "persons": persons,
                    "skipped": skipped, "notes": notes})
    if out is not sys.stdout or notes:
        where = f"wrote {args.output}: " if out is not sys.stdout else ""
        print(f"{where}{frames} frames, {persons} person detections, {sounds} sounds from {args.file} "
              f"({args.format})" + "".join(f"; {n}" for n in notes), file=sys.stderr)
    return 130 if interrupted else 0
