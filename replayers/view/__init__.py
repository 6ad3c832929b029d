"""`owmm view`: look at an episode, and a replay of it, step by step in Rerun.

The log becomes a Rerun recording on two timelines, ``step`` and ``sim_time``: the head
camera with the model's box and target (and a replayed model's), the depth image, the
scene frames with their frustums, the 3D world with the Fetch model posed from the log,
the planned paths and targets, the prompt and answers as text, and the latency and
per-step scores as plots — with a default layout that answers, on the first screen, what
the robot saw, what the model said and what happened.

Saved recordings carry rerun's footer (`rerun rrd verify` passes) and are deterministic by
content: the recording id comes from the episode id, and two exports of one log compare
equal with `rerun rrd compare`. Everything goes through rerun-sdk's public API
(``rr.RecordingStream``, ``rr.send_columns``, ``rerun.blueprint``, ``rerun.urdf``).

    from replayers.view import FileSink, ViewOptions, export
    report = export(Path("ep.mcap"), FileSink(Path("ep.rrd")), ViewOptions(replay=Path("runs/r1")))
"""

import os

# A failed write (disk full) is reported by the file sink in one line of ours, not rerun's
# log lines, unless the user configured rerun's logging. rerun reads RUST_LOG on import.
os.environ.setdefault("RUST_LOG", ",".join(("warn", "re_log_encoding::rrd::file_sink=off",
                                            "re_log_encoding::rrd::encoder=off", "re_sdk::recording_stream=off")))

from replayers.view.blueprint import default_blueprint
from replayers.view.ids import APPLICATION_ID, recording_id_for
from replayers.view.recording import ViewOptions, ViewReport, default_output, export
from replayers.view.robot import find_urdf
from replayers.view.sinks import FileSink, Sink, SpawnSink, WebSink

__all__ = ["APPLICATION_ID", "FileSink", "Sink", "SpawnSink", "ViewOptions", "ViewReport", "WebSink",
           "default_blueprint", "default_output", "export", "find_urdf", "recording_id_for"]
