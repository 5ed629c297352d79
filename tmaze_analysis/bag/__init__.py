"""rosbag2-compatible MCAP bags (Jazzy, metadata version 9), written and read without ROS.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` (profile ``ros2``, ``cdr`` messages,
``ros2msg`` schemas with every dependency's definition appended, rosbag2's channel metadata),
``<name>_1.mcap`` ... when split (``max_duration_s``, rosbag2's max_bag_duration: a file is
finished and the next begun once its messages span that much log time), and ``metadata.yaml``.
rosbags provides the types, CDR serialisation, schema text and type hashes; mcap writes the
files. The writer flushes its open chunk and rewrites metadata.yaml every ``flush_period_s`` of
wall time, so a killed process loses at most that much; the reader reads such a footerless file
up to its last complete chunk, and `recover_bag` (``tmaze bag recover``) rewrites it into a
finished file that every MCAP reader opens.

The modules, one job each: `writer` (the MCAP writer, `BagWriter`, and the metadata both ends
share), `trial` (a trial's messages and `write_trial_bag`), `reader` (`read_bag`, `read_bags`) and
`recovery` (`recover_bag`). The names below are the package's public face.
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
