"""rosbag2-compatible MCAP bags (Jazzy, metadata version 9), written and read without ROS.

The modules, one job each: `writer` (the MCAP writer, `BagWriter`, metadata.yaml and the message
types: what a bag is), `trial` (a trial's messages and `write_trial_bag`, with the recording
convention), `reader` (`read_bag`, `read_bags`: episodes as trials, also from a file a killed
recorder left) and `recovery` (`recover_bag`, ``tmaze bag recover``: such a file made whole).
The names below are the package's public face.
"""

from tmaze_analysis.bag.reader import BinIndex, is_bag, read_bag, read_bags
from tmaze_analysis.bag.recovery import FileRecovery, recover_bag
from tmaze_analysis.bag.trial import write_trial_bag
from tmaze_analysis.bag.writer import (
    CHUNK_SIZE,
    FLUSH_PERIOD_S,
    METADATA_FILE,
    BagError,
    BagWriter,
    typestore,
)

__all__ = [
    "CHUNK_SIZE",
    "FLUSH_PERIOD_S",
    "METADATA_FILE",
    "BagError",
    "BagWriter",
    "BinIndex",
    "FileRecovery",
    "is_bag",
    "read_bag",
    "read_bags",
    "recover_bag",
    "typestore",
    "write_trial_bag",
]
