"""`recover_bag` (``tmaze bag recover``): a bag whose recorder was killed mid-file, rewritten into
finished files that every MCAP reader opens.

It never touches a file it cannot make whole: everything is checked before anything is written,
and a bag that is still being recorded, or a file that is no MCAP file, is refused (BagError)
with every file left as it is. A live recording is told by the flock its writer holds on the open
file (tmaze_analysis.bag.writer.writer_holds), and, for a writer that takes no lock, by an
unfinished file that is still growing: one changed under `QUIET_S` ago is watched until it has
been quiet that long (tmaze's writer flushes every 0.5 s).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from tmaze_analysis.bag.chunks import check_chunks
from tmaze_analysis.bag.reader import bag_files
from tmaze_analysis.bag.writer import (
    CHUNK_SIZE,
    FLUSH_PERIOD_S,
    METADATA_FILE,
    BagError,
    FileStats,
    bag_information,
    finish_mcap,
    write_metadata,
    writer_holds,
)

# An unfinished file unchanged this long is taken to have no live writer (two flush periods).
QUIET_S = 2 * FLUSH_PERIOD_S


@dataclass(frozen=True)
class FileRecovery:
    """What `recover_bag` did to one .mcap file."""

    file: Path
    recovered: bool  # False: it was finished already and is kept as it is
    messages: int
    lost_bytes: int  # the unfinished record at the end (part of a chunk), dropped
    empty: bool = False  # cut before the end of its header: left as it is, out of metadata.yaml


def _summary(file: Path) -> Any:
    """The file's summary if it ends in one and a footer (then every MCAP reader opens it)."""
    try:
        with file.open("rb") as stream:
            return make_reader(stream).get_summary()
    except Exception:  # the end magic, footer or summary missing or cut: not finished
        return None


def _whole_records(file: Path) -> tuple[Header, list[Schema | Channel | Message | Metadata], int]:
    """The file's header, its records up to its last whole chunk, and the bytes they span."""
    check_chunks(file)  # the stream reader below inflates each chunk whole
    header, records, good = None, [], 0
    with file.open("rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Header):
                    header = record
                elif isinstance(record, Schema | Channel | Message | Metadata):
                    records.append(record)
                good = stream.tell()
        except Exception as exc:  # a record cut off by the end of the file, or a corrupt one
            # What tells truncation from corruption is that the failing read hit the end.
            if stream.tell() < size:
                raise BagError(
                    f"{file}: corrupt at byte {good} of {size}, not unfinished: {exc}"
                ) from exc
    if header is None:
        raise BagError(f"{file}: not an MCAP file, or cut before the end of its header")
    return header, records, good


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _cut_before_its_header(file: Path) -> bool:
    """A file begun just before a kill: shorter than the magic and header record, and what it
    holds of them is theirs (no message can be in it)."""
    with file.open("rb") as stream:
        start = stream.read(len(_MCAP_MAGIC))
        try:
            whole = next(iter(StreamReader(stream, skip_magic=True).records), None)
        except Exception:  # cut inside the header record
            whole = None
    return _MCAP_MAGIC.startswith(start) and not isinstance(whole, Header)


class _Rewrite:
    """A finished copy of an unfinished file's whole records, beside it until renamed over it."""

    def __init__(self, file: Path, stats: FileStats) -> None:
        header, records, good = _whole_records(file)
        self.file, self.lost_bytes = file, file.stat().st_size - good
        self.tmp = file.with_name(f".{file.name}.recovering")
        self.stream = self.tmp.open("wb")
        try:
            self._copy(header, records, stats)
        except BaseException:
            self.abort()
            raise

    def _copy(
        self, header: Header, records: list[Schema | Channel | Message | Metadata], stats: FileStats
    ) -> None:
        self.writer = Writer(self.stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self.writer.start(profile=header.profile, library=header.library)
        self.channels: dict[int, tuple[str, str, dict[str, str], int]] = {}
        schemas: dict[int, tuple[int, str]] = {}
        ids: dict[int, int] = {}
        for r in records:
            if isinstance(r, Schema) and r.id not in schemas:
                schemas[r.id] = (self.writer.register_schema(r.name, r.encoding, r.data), r.name)
            elif isinstance(r, Channel) and r.id not in ids:
                schema_id, type_name = schemas.get(r.schema_id, (0, ""))
                ids[r.id] = self.writer.register_channel(
                    r.topic, r.message_encoding, schema_id, dict(r.metadata)
                )
                self.channels[r.id] = (r.topic, type_name, dict(r.metadata), 0)
            elif isinstance(r, Message) and r.channel_id in ids:
                self.writer.add_message(
                    ids[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence
                )
                topic, type_name, metadata, n = self.channels[r.channel_id]
                self.channels[r.channel_id] = (topic, type_name, metadata, n + 1)
                stats.note(r.log_time)
            elif isinstance(r, Metadata):
                self.writer.add_metadata(r.name, dict(r.metadata))

    def abort(self) -> None:
        """Drop the copy: the original stays as it was."""
        self.stream.close()
        self.tmp.unlink(missing_ok=True)

    def commit(self, information: Mapping[str, Any]) -> None:
        finish_mcap(self.writer, information)
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()
        self.tmp.replace(self.file)


def _growing(file: Path, quiet_s: float = QUIET_S) -> bool:
    """Whether ``file`` changes within ``quiet_s`` of its last modification (waits at most that
    long, and only for a file changed under ``quiet_s`` ago)."""
    before = file.stat()
    age = time.time() - before.st_mtime
    if age >= quiet_s:
        return False
    time.sleep(quiet_s - age)
    after = file.stat()
    return (after.st_size, after.st_mtime_ns) != (before.st_size, before.st_mtime_ns)


def _refuse_if_written(file: Path) -> None:
    if writer_holds(file):
        raise BagError(
            f"{file} is being recorded (its writer holds it open): stop the recorder first "
            "(SIGINT finishes the bag itself); nothing was changed"
        )


def recover_bag(path: str | os.PathLike[str]) -> list[FileRecovery]:
    """Rewrite every unfinished .mcap file of a bag (a recorder killed mid-file) into a finished
    one that rosbags, mcap and Foxglove open, keeping every whole chunk, and metadata.yaml to
    match; finished files are kept as they are. A file of a bag directory cut before the end of
    its header (begun just before the kill: nothing in it) is left as it is and out of
    metadata.yaml. Returns one entry per file.

    BagError, with nothing changed, for a bag still being recorded, a file that is not an MCAP
    file (a single file given that holds no whole header, or a file of the bag that is corrupt),
    or a bag whose files cannot be read."""
    path = Path(path)
    single = path.is_file()
    files = [path] if single else bag_files(path)[0]
    order = {f: k for k, f in enumerate(files)}
    for file in files:
        _refuse_if_written(file)
    empty = [f for f in files if _cut_before_its_header(f)]
    if single and empty:
        raise BagError(
            f"{path}: not an MCAP file ({path.stat().st_size} bytes, no whole MCAP header); "
            "nothing to recover, left as it is"
        )
    results = [FileRecovery(f, False, 0, 0, empty=True) for f in empty]
    files = [f for f in files if f not in empty]
    for file in files:
        with file.open("rb") as stream:
            if stream.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
                raise BagError(
                    f"{file}: not an MCAP file (it does not begin with the MCAP magic); "
                    "nothing was changed"
                )
    summaries = {f: _summary(f) for f in files}
    for file in files:
        if summaries[file] is None and _growing(file):
            raise BagError(
                f"{file} is unfinished and still growing: a recorder is writing it; stop it "
                "first; nothing was changed"
            )
    stats = [FileStats(f.name) for f in files]
    topics = _TopicTable()
    rewrites: list[_Rewrite] = []
    try:
        for file, stat in zip(files, stats, strict=True):
            summary = summaries[file]
            if summary is None:
                rewrite = _Rewrite(file, stat)
                rewrites.append(rewrite)
                for topic, type_name, metadata, n in rewrite.channels.values():
                    topics.add(topic, type_name, metadata, n)
                results.append(FileRecovery(file, True, stat.count, rewrite.lost_bytes))
                continue
            counts = summary.statistics.channel_message_counts
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                type_name = schema.name if schema else ""
                topics.add(channel.topic, type_name, channel.metadata, counts.get(channel_id, 0))
            st = summary.statistics
            stat.count, stat.start_ns, stat.end_ns = (
                st.message_count,
                st.message_start_time,
                st.message_end_time,
            )
            results.append(FileRecovery(file, False, stat.count, 0))
        for file in files:  # a recorder started meanwhile
            _refuse_if_written(file)
    except BaseException:
        for rewrite in rewrites:
            rewrite.abort()
        raise
    information = bag_information(stats, topics.entries(), _raw_custom_data(path))
    for rewrite in rewrites:
        rewrite.commit(information)
    if path.is_dir():
        write_metadata(path, information)
    return sorted(results, key=lambda r: order[r.file])


def _raw_custom_data(path: Path) -> Mapping[str, str] | None:
    """The custom_data of a bag's metadata.yaml as written (strings), if it can be read."""
    try:
        info = yaml.safe_load((path / METADATA_FILE).read_text(encoding="utf-8"))
        return info["rosbag2_bagfile_information"].get("custom_data")
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return None


class _TopicTable:
    """The topics of a bag's files for metadata.yaml: QoS and type hash from their channels."""

    def __init__(self) -> None:
        self._meta: dict[str, dict[str, Any]] = {}
        self._counts: dict[str, int] = {}

    def add(self, topic: str, type_name: str, metadata: Mapping[str, str], n: int) -> None:
        self._counts[topic] = self._counts.get(topic, 0) + n
        if topic in self._meta:
            return
        try:
            qos = yaml.safe_load(metadata.get("offered_qos_profiles", "")) or []
        except yaml.YAMLError:
            qos = []
        self._meta[topic] = {
            "name": topic,
            "type": type_name,
            "serialization_format": "cdr",
            "offered_qos_profiles": qos,
            "type_description_hash": metadata.get("topic_type_hash", ""),
        }

    def entries(self) -> list[dict[str, Any]]:
        return [
            {"topic_metadata": m, "message_count": self._counts[t]} for t, m in self._meta.items()
        ]
