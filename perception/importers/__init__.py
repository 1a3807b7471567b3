"""Importers: what robots already record, as frame sources (``--format NAME`` of every command
that reads frames, and ``ioi import``). Registering them imports nothing heavy."""

from __future__ import annotations

from typing import Any

from ..io.sources import register_source

__all__ = ["IMPORTERS"]


def _odas(path: Any, **kw: Any) -> Any:
    from .odas import OdasSource
    return OdasSource(path, **kw)


def _hark(path: Any, **kw: Any) -> Any:
    from .hark import HarkSource
    return HarkSource(path, **kw)


def _kinect(path: Any, **kw: Any) -> Any:
    from .kinect import KinectBodies
    return KinectBodies(path, **kw)


def _rosbag(path: Any, **kw: Any) -> Any:
    from .rosbag import RosbagSource
    return RosbagSource(path, **kw)


IMPORTERS = {"rosbag": "ROS 1 or ROS 2 bag with ROS4HRI (or HARK) topics, read with rosbags",
             "odas": "ODAS SSL/SST JSON stream (a file)",
             "hark": "HARK HarkSource messages (rostopic echo YAML)",
             "kinect": "Azure Kinect Body Tracking JSON (offline_processor)"}

register_source("odas", _odas, suffixes=(".odas",), doc=IMPORTERS["odas"])
register_source("hark", _hark, suffixes=(".hark",), doc=IMPORTERS["hark"])
register_source("kinect", _kinect, suffixes=(".k4abt.json",), doc=IMPORTERS["kinect"])
register_source("rosbag", _rosbag, suffixes=(".bag",), doc=IMPORTERS["rosbag"],
                folder=lambda p: (p / "metadata.yaml").is_file())
