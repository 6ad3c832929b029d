"""Real robot logs: convert ROS 1 / ROS 2 bags into owmm episode logs (`owmm convert`).

    from recorders.rosbag import ConvertOptions, convert
    report = convert(["run.bag"], "run.mcap", ConvertOptions(steps="every:2"))

Modules, one job each: `bag` (open and read bags), `topicmap` (which topic is which),
`index` (pass 1), `plan` (steps, scene frames, pairing and tolerances), `images`
(decoding), `poses` (tf), `schedule` (--steps / --scene-frames), `labels` (ground truth),
`output` (pass 2: the log), `restore` (an owmm log, or a ROS tool's copy of one, back to
the same episode), `convert` (the whole job).
"""

from recorders.rosbag.convert import ConvertOptions, ConvertReport, convert
from recorders.rosbag.errors import (
                                     BagError,
                                     ConvertError,
                                     LabelsError,
                                     NothingToConvertError,
                                     ScheduleError,
                                     StrictError,
                                     TopicMapError,
                                     UnsupportedImageError,
)
from recorders.rosbag.topicmap import FETCH, PROFILES, TopicMap, load_topic_map

__all__ = ["BagError", "ConvertError", "ConvertOptions", "ConvertReport", "FETCH", "LabelsError",
           "NothingToConvertError", "PROFILES", "ScheduleError", "StrictError", "TopicMap",
           "TopicMapError", "UnsupportedImageError", "convert", "load_topic_map"]
