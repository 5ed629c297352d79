"""What a running recorder has written so far, read as another process reads it: from its bag's
metadata.yaml, which the writer rewrites every flush (tmaze_analysis/bag/writer.py)."""

from pathlib import Path

import yaml


def recorded_counts(bag: Path) -> dict[str, int]:
    """Messages per topic the recorder has written so far; empty before the first flush."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {
            t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]
        }
    except (OSError, TypeError, KeyError):
        return {}
