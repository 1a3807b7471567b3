"""Perception: from what a robot perceives to the inputs of the IoI machine (installed as
``ioi_fsm.perception``; the core, :mod:`ioi_fsm`, never imports it).

The folders follow the data, each importing only from those above it:

* ``errors``, ``frame``: the errors (each says where) and the frame contract (Person, Sound,
  Truth, Frame, Detection); ``specialize``: per-instance code copies for the hot loops;
* ``io``: the ``ioi-trace`` reader and writer, the event log, merging, and the
  ``FrameSource`` / ``EventSink`` seams with their registry of source formats;
* ``frontend``: the settings, eq. (1), the face decision, the cue registry (the cue set as
  data) and the per-frame front end with its track table;
* ``decisions``: per-cue decision strategies (debouncing, Bayes filters);
* ``detectors``: the detector (front end + strategy + machine), the joint intent detector,
  and the filter parameters;
* ``runner``: a source through detectors into sinks, with hooks;
* ``audio``: sound source localization (arrays, localizer, source tracker, WAV files);
* ``simulation``, ``evaluation``, ``learning``, ``plots``: the simulated experiment, the
  scores, ``ioi fit``, the figures;
* ``commands``: the ``ioi`` subcommands, each registering itself.

docs/architecture.md draws the layers and says where a new sensor, runtime or detector goes.
"""

__all__: list[str] = []
