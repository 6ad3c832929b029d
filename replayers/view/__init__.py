"""`owmm view`: look at an episode, and a replay of it, step by step in Rerun.

The log becomes a Rerun recording on two timelines, ``step`` and ``sim_time``: the head
camera with the model's box and target (and a replayed model's), the depth image, the
scene frames with their frustums, the 3D world with the Fetch model posed from the log,
the planned paths and targets, the prompt and answers as text, and the latency and
per-step scores as plots — with a default layout that answers, on the first screen, what
the robot saw, what the model said and what happened.

Saved recordings are deterministic: the recording id comes from the episode id and the
same log gives the same .rrd, byte for byte (see `rrdfile` for how).

    from replayers.view import FileSink, ViewOptions, export
    report = export(Path("ep.mcap"), FileSink(Path("ep.rrd")), ViewOptions(replay=Path("runs/r1")))
"""

import atexit
import os

# A saved view has no footer on purpose (see `rrdfile`): keep rerun's warning about that off
# the terminal unless the user configured rerun's logging. rerun reads RUST_LOG on import.
# A failed write (disk full) is reported by the file sink in one line of ours, not rerun's.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=off,re_sdk::recording_stream=off")

import rerun_bindings as _bindings  # noqa: E402

# The view talks to rerun-sdk's native layer without importing its Python package, so it
# installs what `import rerun` would: a clean shutdown at exit, and the cleanup a forked
# child needs of the parent's recording streams.
atexit.register(_bindings.shutdown)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_bindings.cleanup_if_forked_child)

from replayers.view.blueprint import default_blueprint  # noqa: E402
from replayers.view.recording import ViewOptions, ViewReport, default_output, export  # noqa: E402
from replayers.view.ids import APPLICATION_ID, recording_id_for  # noqa: E402
from replayers.view.robot import find_urdf  # noqa: E402
from replayers.view.sinks import FileSink, Sink, SpawnSink, WebSink  # noqa: E402

__all__ = ["APPLICATION_ID", "FileSink", "Sink", "SpawnSink", "ViewOptions", "ViewReport", "WebSink",
           "default_blueprint", "default_output", "export", "find_urdf", "recording_id_for"]
