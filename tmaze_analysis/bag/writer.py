"""The MCAP writer of rosbag2 bags (Jazzy, metadata version 9), without ROS.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` (profile ``ros2``, ``cdr`` messages,
``ros2msg`` schemas with every dependency's definition appended, rosbag2's channel metadata),
``<name>_1.mcap`` ... when split (``max_duration_s``, rosbag2's max_bag_duration: a file is
finished and the next begun once its messages span that much log time), and ``metadata.yaml``.
rosbags provides the types, CDR serialisation, schema text and type hashes; mcap writes the
files. The writer flushes its open chunk and rewrites metadata.yaml every ``flush_period_s`` of
wall time, so a killed process loses at most that much (what the reader and `recover_bag` then
make of such a file: tmaze_analysis.bag.reader, tmaze_analysis.bag.recovery). The open file is
held with an exclusive flock for as long as it is written (`writer_holds`): the kernel drops it
when the writer finishes the file or its process dies, so `recover_bag` can tell a live
recording from a killed one.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from importlib.metadata import version
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self

import yaml
from mcap.writer import CompressionType, Writer

from tmaze_contract.cdr import typestore
from tmaze_contract.topics import TOPICS, TopicSpec

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

METADATA_FILE = "metadata.yaml"
_METADATA_TMP = "metadata.yaml.tmp"
# The chunk size of rosbag2's MCAP writer (mcap C++ default): bounds memory and what a crash loses.
CHUNK_SIZE = 768 * 1024
FLUSH_PERIOD_S = 0.5
# libyaml when present: metadata.yaml is rewritten every flush, under the writer's lock.
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LIBRARY = f"tmaze (mcap-python {version('mcap')}, rosbags {version('rosbags')})"


class BagError(Exception):
    """A bag that cannot be written or read; the message names the file and what was readable."""


@cache
def _schema(msgtype: str) -> tuple[bytes, str]:
    """ros2msg schema text (the type, then each dependency after a ``MSG:`` rule), RIHS01 hash."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text.encode(), typestore().hash_rihs01(msgtype)


def lock_for_writing(fd: int) -> None:
    """Hold an open .mcap file's exclusive flock while it is written (see `writer_holds`)."""
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def writer_holds(file: Path) -> bool:
    """Whether a live writer holds ``file`` (its flock, `lock_for_writing`). flock is per open
    file, so this also sees a writer in this process."""
    with file.open("rb") as stream:
        try:
            fcntl.flock(stream.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(stream.fileno(), fcntl.LOCK_UN)
    return False


def _prepare_directory(path: Path, overwrite: bool) -> None:
    """Create the bag directory, removing an existing bag only when asked to."""
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise BagError(f"{path} exists; refusing to overwrite it (pass overwrite=True)")
        if not path.is_dir() or path.is_symlink():
            raise BagError(f"{path} exists and is not a bag directory; not removing it")
        # Only ever delete what a bag consists of, never a directory that merely has its name.
        foreign = [
            p.name
            for p in path.iterdir()
            if not (
                p.is_file() and (p.suffix == ".mcap" or p.name in {METADATA_FILE, _METADATA_TMP})
            )
        ]
        if foreign:
            raise BagError(f"{path} is not a bag (it holds {sorted(foreign)[:5]}); not removing it")
        shutil.rmtree(path)
    path.mkdir(parents=True)


def _topic_specs(topics: Iterable[str | TopicSpec]) -> list[TopicSpec]:
    specs = []
    for topic in topics:
        if isinstance(topic, TopicSpec):
            specs.append(topic)
        elif topic in TOPICS:
            specs.append(TOPICS[topic])
        else:
            raise BagError(f"unknown topic {topic!r}: pass a TopicSpec for topics outside TOPICS")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise BagError(f"topics declared twice: {sorted({n for n in names if names.count(n) > 1})}")
    return specs


@dataclass
class FileStats:
    """What metadata.yaml says about one .mcap file of a bag."""

    name: str
    start_ns: int | None = None
    end_ns: int = 0
    count: int = 0
    first_ns: int | None = None  # the log time of its first message, where its duration counts

    def note(self, log_time_ns: int, n: int = 1) -> None:
        if self.first_ns is None:
            self.first_ns = log_time_ns
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        self.end_ns = max(self.end_ns, log_time_ns)
        self.count += n


def bag_information(
    files: list[FileStats],
    topics: list[dict[str, Any]],
    custom_data: Mapping[str, str] | None,
) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (version 9), keys in the order rosbag2 writes them.

    ``topics``: one ``{"topic_metadata": {...}, "message_count": n}`` entry per topic."""
    starts = [f.start_ns for f in files if f.count and f.start_ns is not None]
    start = min(starts) if starts else 0
    total = sum(f.count for f in files)
    end = max((f.end_ns for f in files if f.count), default=start)

    def span(f: FileStats) -> dict[str, Any]:
        first = f.start_ns if f.count and f.start_ns is not None else 0
        return {
            "path": f.name,
            "starting_time": {"nanoseconds_since_epoch": first},
            "duration": {"nanoseconds": f.end_ns - first if f.count else 0},
            "message_count": f.count,
        }

    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start if total else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.name for f in files],
        "files": [span(f) for f in files],
        "custom_data": dict(custom_data or {}) or None,
        "ros_distro": "jazzy",
    }


def write_metadata(directory: Path, information: Mapping[str, Any]) -> None:
    """metadata.yaml, written aside and renamed: a crash never leaves half of one."""
    tmp = directory / _METADATA_TMP
    text = yaml.dump(
        {"rosbag2_bagfile_information": dict(information)}, Dumper=_YAML_DUMPER, sort_keys=False
    )
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(directory / METADATA_FILE)


def finish_mcap(writer: Writer, information: Mapping[str, Any]) -> None:
    # rosbag2's MCAP plugin keeps the bag metadata in the file too (`ros2 bag reindex`).
    serialized = yaml.dump(dict(information), Dumper=_YAML_DUMPER, sort_keys=False)
    writer.add_metadata("rosbag2", {"serialized_metadata": serialized})
    writer.finish()


class BagWriter:
    """Write a rosbag2 MCAP bag, ``<name>_0.mcap`` (then ``_1`` ... if split); use as a context
    manager.

    ``write`` stores already-serialised CDR bytes as they are (what a recorder receives);
    ``write_message`` serialises a rosbags message object first. Messages go into zstd chunks of
    at most about ``chunk_size`` bytes. A background thread flushes the open chunk and rewrites
    metadata.yaml every ``flush_period_s`` seconds of wall time while there is news, so a process
    killed at any moment leaves a bag whose last complete chunk is at most that old.
    ``custom_data`` (str -> str) goes to metadata.yaml as rosbag2's custom_data. With
    ``max_duration_s``, a message whose log time is that far past its file's first one finishes
    the file and goes into the next, so only the last file of a killed recording is unfinished.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        topics: Iterable[str | TopicSpec],
        overwrite: bool = False,
        *,
        custom_data: Mapping[str, str] | None = None,
        flush_period_s: float = FLUSH_PERIOD_S,
        chunk_size: int = CHUNK_SIZE,
        max_duration_s: float | None = None,
    ) -> None:
        """Create the bag directory and the first MCAP file, and declare every topic."""
        self.path = Path(path)
        specs = _topic_specs(topics)
        if max_duration_s is not None and not max_duration_s > 0:
            raise BagError(f"max_duration_s must be positive, got {max_duration_s}")
        self._max_duration_ns = None if max_duration_s is None else round(max_duration_s * 1e9)
        self._chunk_size = chunk_size
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        _prepare_directory(self.path, overwrite)
        self._specs: dict[str, TopicSpec] = {spec.name: spec for spec in specs}
        self._counts: dict[str, int] = dict.fromkeys(self._specs, 0)
        self._files: list[FileStats] = []
        self._open_file()
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self._error: BaseException | None = None
        self._write_metadata()
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_periodically,
            args=(flush_period_s,),
            name=f"bag flush {self.path.name}",
            daemon=True,
        )
        self._flusher.start()

    def __enter__(self) -> Self:
        """Return the open writer."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the bag, also after an error: what was written so far stays readable."""
        self.close()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def files(self) -> list[Path]:
        """The bag's .mcap files so far, the open one last."""
        with self._lock:
            return [self.path / f.name for f in self._files]

    def _open_file(self) -> None:
        """Begin the next .mcap file, declaring every topic in it."""
        stats = FileStats(f"{self.path.name}_{len(self._files)}.mcap")
        self._stream = (self.path / stats.name).open("xb")
        lock_for_writing(self._stream.fileno())
        self._writer = Writer(
            self._stream, chunk_size=self._chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="ros2", library=_LIBRARY)
        self._stream.flush()  # the header on disk at once: a file killed now is empty, not cut
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for spec in self._specs.values():
            text, type_hash = _schema(spec.msgtype)
            if spec.msgtype not in schema_ids:
                schema_ids[spec.msgtype] = self._writer.register_schema(
                    spec.msgtype, "ros2msg", text
                )
            metadata = {
                "offered_qos_profiles": spec.qos.rosbag2_yaml(),
                "topic_type_hash": type_hash,
            }
            self._channels[spec.name] = self._writer.register_channel(
                spec.name, "cdr", schema_ids[spec.msgtype], metadata
            )
        self._files.append(stats)

    def _finish_file(self) -> None:
        self._writer.flush()
        finish_mcap(self._writer, self._bag_information())
        self._stream.close()

    def _roll_if_due(self, log_time_ns: int) -> None:
        """Finish the open file and begin the next if this message is ``max_duration_s`` past
        the file's first one (not its earliest: a stray old stamp must not split every message)."""
        first = self._files[-1].first_ns
        if self._max_duration_ns is None or first is None:
            return
        if log_time_ns - first >= self._max_duration_ns:
            self._finish_file()
            self._open_file()
            self._write_metadata()

    def write(
        self,
        topic: str,
        serialized_cdr: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message; ``log_time_ns`` is the receive (or simulation) time."""
        with self._lock:
            self._check_open()
            if topic not in self._channels:
                raise BagError(
                    f"{self.path}: topic {topic!r} was not declared when opening the bag"
                )
            self._append(topic, serialized_cdr, log_time_ns, publish_time_ns)

    def write_message(
        self, topic: str, msg: Msg, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Serialise a rosbags message object (of the topic's type) to CDR and append it."""
        spec = self._specs.get(topic)
        if spec is None:
            raise BagError(f"{self.path}: topic {topic!r} was not declared when opening the bag")
        data = typestore().serialize_cdr(msg, spec.msgtype, little_endian=True)
        self.write(topic, data, log_time_ns, publish_time_ns)

    def write_many(self, items: list[tuple[str, bytes]], log_time_ns: int) -> None:
        """Append several messages with one log time under one lock (the trial writer's path)."""
        with self._lock:
            self._check_open()
            if not items:
                return
            self._roll_if_due(log_time_ns)
            add = self._writer.add_message
            for topic, data in items:
                add(self._channels[topic], log_time_ns, data, log_time_ns)
                self._counts[topic] += 1
            self._note_time(log_time_ns, len(items))

    def _append(
        self,
        topic: str,
        data: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None,
    ) -> None:
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._roll_if_due(log_time_ns)
        # bytes(x) is x for bytes: only a memoryview (rosbags' serialize_cdr) is copied
        self._writer.add_message(self._channels[topic], log_time_ns, bytes(data), publish)
        self._counts[topic] += 1
        self._note_time(log_time_ns)

    def _note_time(self, log_time_ns: int, n: int = 1) -> None:
        self._files[-1].note(log_time_ns, n)
        self._dirty = True

    def flush(self) -> None:
        """Write the open chunk and an up-to-date metadata.yaml now."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer, rosbag2 metadata record) and metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._flusher.join()
        with self._lock:
            self._finish_file()
            self._write_metadata()
        if self._error is not None:
            raise BagError(f"{self.path}: a background flush failed") from self._error

    def _check_open(self) -> None:
        if self._error is not None:
            raise BagError(f"{self.path}: a background flush failed") from self._error
        if self._closed:
            raise BagError(f"{self.path}: the bag is closed")

    def _flush_locked(self) -> None:
        self._writer.flush()
        self._write_metadata()
        self._dirty = False

    def _flush_periodically(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            with self._lock:
                if not self._dirty or self._closed:
                    continue
                try:
                    self._flush_locked()
                except Exception as exc:  # kept for the writer's next call, which raises it
                    self._error = exc
                    return

    def _bag_information(self) -> dict[str, Any]:
        topics = [
            {
                "topic_metadata": {
                    "name": spec.name,
                    "type": spec.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": spec.qos.rosbag2_profiles(),
                    "type_description_hash": _schema(spec.msgtype)[1],
                },
                "message_count": self._counts[spec.name],
            }
            for spec in self._specs.values()
        ]
        return bag_information(self._files, topics, self._custom_data)

    def _write_metadata(self) -> None:
        write_metadata(self.path, self._bag_information())
