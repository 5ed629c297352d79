"""The reader of bags: a bag's episodes as trials (`TrialArrays`), whether `write_trial_bag` or
the recorder node wrote it, or a real robot's recording without task events.

An intact file is read through rosbags' index; a file without a summary or footer (a killed
recorder) is streamed up to its last complete chunk.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap.reader import NonSeekingReader
from rosbags.rosbag2 import Reader, ReaderError

from tmaze_analysis.bag.chunks import check_chunks
from tmaze_analysis.bag.writer import METADATA_FILE, BagError
from tmaze_analysis.records import TrialArrays
from tmaze_contract import topics as tp
from tmaze_contract.cdr import typestore
from tmaze_contract.topics import TOPICS
from tmaze_controller.sensors import CAMERA_HEIGHT, CAMERA_WIDTH, image_to_grey
from tmaze_sim.events import EventError, count_field, parse_event

_log = logging.getLogger(__name__)

BinIndex = Callable[[np.ndarray], np.ndarray]

# The sensor topics, each read into one row per message: the readings the controller answered,
# from which the analyses rebuild the network's inputs (the image reduced to 10 x 8 grey as the
# controller node reduces it).
_SENSOR_ROWS: dict[str, Callable[[Any], np.ndarray]] = {
    **{topic: (lambda msg: np.array([msg.range], np.float64)) for topic in tp.RANGE_TOPICS},
    tp.IMU_TOPIC: lambda msg: np.array(
        [msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z]
    ),
    tp.CAMERA_TOPIC: lambda msg: image_to_grey(
        msg.data, msg.width, msg.height, msg.encoding, msg.step
    ).reshape(-1),
}
# The per-step topics the analysis needs, plus the events that delimit episodes.
# The epuck_ros2 camera's topic (its driver namespace's image_raw), read as tmaze's camera.
DRIVER_CAMERA_TOPIC = "/image_raw"
_READ_TOPICS = frozenset(
    {tp.ODOM_TOPIC, tp.ACTIVITY_TOPIC, tp.WHEEL_TOPIC, tp.EVENTS_TOPIC, *_SENSOR_ROWS}
)


def _has_driver_camera(file: Path, prefix: str) -> bool:
    """Whether ``file`` holds the epuck_ros2 camera's topic under ``prefix`` and not tmaze's (a
    real robot recorded with `camera/image_raw:=image_raw`); False if its index is unreadable."""
    try:
        reader = Reader(file)
        reader.open()
    except Exception:  # ReaderError, OSError, and what rosbags' parsers meet in a corrupt file
        return False
    try:
        topics = {c.topic for c in reader.connections}
    finally:
        reader.close()
    return prefix + DRIVER_CAMERA_TOPIC in topics and prefix + tp.CAMERA_TOPIC not in topics


class _RawMessages:
    """Serialised messages of some topics of one .mcap file, in log-time (file) order.

    rosbags reads an intact file through its index. A file without a summary or footer (a crash)
    or that rosbags otherwise refuses is streamed record by record by mcap instead, up to the end
    of its last complete chunk; ``truncated`` then tells whether the file ended mid-record.
    """

    def __init__(self, file: Path, topics: frozenset[str], empty_ok: bool = False) -> None:
        """``empty_ok``: a file cut before its first chunk holds nothing, not an error (the
        last file of a split bag, begun just before its recorder was killed)."""
        self.file = file
        self.topics = topics
        self.empty_ok = empty_ok
        self.truncated = False

    def __iter__(self) -> Iterator[tuple[str, str, bytes]]:
        """Yield (topic, ROS type name, CDR bytes)."""
        check_chunks(self.file)  # before any reader inflates a chunk whole
        try:
            reader = Reader(self.file)
            reader.open()
        except Exception as exc:  # ReaderError, OSError, or a parser's error on a corrupt file
            _log.debug("%s: rosbags cannot open it (%s); streaming it instead", self.file, exc)
            yield from self._stream(str(exc))
            return
        count = 0
        try:
            connections = [c for c in reader.connections if c.topic in self.topics]
            if connections:
                for connection, _, data in reader.messages(connections):
                    count += 1
                    yield connection.topic, connection.msgtype, data
        except Exception as exc:  # any failure of the library while decoding the file
            raise BagError(
                f"{self.file}: corrupt; {count} messages of {sorted(self.topics)} read before "
                f"that: {exc}"
            ) from exc
        finally:
            reader.close()

    def _stream(self, why: str) -> Iterator[tuple[str, str, bytes]]:
        total = 0
        with self.file.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            reader = NonSeekingReader(stream, validate_crcs=True)
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    total += 1
                    if channel.topic in self.topics:
                        yield channel.topic, schema.name if schema else "", message.data
            except Exception as exc:  # a record cut off by the end of the file, or a corrupt one
                # mcap reports a cut-off record variously (EndOfFile, short struct or chunk);
                # what tells truncation from corruption is that the failing read hit the end.
                if stream.tell() < size:
                    raise BagError(
                        f"{self.file}: corrupt or not MCAP at byte {stream.tell()} of {size} "
                        f"({exc!r}); {total} messages readable before it (rosbags: {why})"
                    ) from exc
                if total == 0 and not self.empty_ok:
                    raise BagError(
                        f"{self.file}: ends before its first complete chunk ({exc!r}); "
                        f"no message readable (rosbags: {why})"
                    ) from exc
                self.truncated = True
                _log.warning(
                    "%s: cut short (%s); read %d messages, up to its last complete chunk",
                    self.file,
                    why,
                    total,
                )


class _Rows:
    """Append-only (stamp, values) table that grows by doubling: no per-message objects kept."""

    def __init__(self) -> None:
        self.stamps = np.empty(0, dtype=np.int64)
        self.values: np.ndarray | None = None
        self.n = 0

    def append(self, stamp: int, values: np.ndarray, what: str) -> None:
        if self.values is None:
            self.values = np.empty((256, len(values)))
            self.stamps = np.empty(256, dtype=np.int64)
        elif len(values) != self.values.shape[1]:
            raise BagError(
                f"{what}: {len(values)} values where earlier messages had {self.values.shape[1]}"
            )
        if self.n == len(self.stamps):
            self.stamps = np.resize(self.stamps, 2 * self.n)
            self.values = np.resize(self.values, (2 * self.n, self.values.shape[1]))
        self.stamps[self.n] = stamp
        self.values[self.n] = values
        self.n += 1

    def take_from(self, stamp: int) -> _Rows:
        """Remove the rows stamped at or after ``stamp`` and return them, in order."""
        taken = _Rows()
        if self.values is None:
            return taken
        mine, values = self.stamps[: self.n], self.values[: self.n]
        late = mine >= stamp
        if late.any():
            taken.stamps, taken.values, taken.n = mine[late], values[late], int(late.sum())
            keep = int(self.n - taken.n)
            self.stamps[:keep], self.values[:keep] = mine[~late], values[~late]
            self.n = keep
        return taken

    def aligned(self, stamps: np.ndarray, width: int) -> np.ndarray:
        """Values at the given sorted stamps; NaN rows where no message has that stamp.

        ``width`` is the row width when no message was read at all.
        """
        if self.values is not None:
            width = self.values.shape[1]
        out = np.full((len(stamps), width), np.nan)
        if self.values is None or not len(stamps):
            return out
        mine = self.stamps[: self.n]
        pos = np.minimum(np.searchsorted(stamps, mine), len(stamps) - 1)
        hit = stamps[pos] == mine
        out[pos[hit]] = self.values[: self.n][hit]
        return out


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Episode:
    """The messages of one episode, from its episode_start event on."""

    def __init__(self, start: dict[str, Any], source: Path) -> None:
        self.seed = start.get("seed")
        self.events = [start]
        self.source = source
        self.odom = _Rows()
        self.activity = _Rows()
        self.wheel = _Rows()
        self.sensors = {topic: _Rows() for topic in _SENSOR_ROWS}
        self.end: dict[str, Any] | None = None
        self.odom_at_end = 0  # /odom rows read before the episode_end
        self.truncated = False

    @property
    def first_stamp(self) -> int | None:
        return int(self.odom.stamps[0]) if self.odom.n else None

    def claim(self, other: _Episode, stamp: int) -> None:
        """Take over the rows of ``other`` stamped at or after this episode's start."""
        self.odom = other.odom.take_from(stamp)
        self.activity = other.activity.take_from(stamp)
        self.wheel = other.wheel.take_from(stamp)
        self.sensors = {t: rows.take_from(stamp) for t, rows in other.sensors.items()}

    @property
    def steps(self) -> int | None:
        """The number of commands the episode ran, its episode_end's ``steps``, if stated."""
        steps = (self.end or {}).get("steps")
        return (
            steps if isinstance(steps, int) and not isinstance(steps, bool) and steps >= 0 else None
        )

    def step_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The episode's step stamps (sorted, unique) and each one's first /odom row."""
        steps = self.steps
        n = min(self.odom_at_end, self.odom.n) if self.end and steps is None else self.odom.n
        stamps, first = np.unique(self.odom.stamps[:n], return_index=True)
        if steps is not None:  # the readings after the last command answer no command
            stamps, first = stamps[:steps], first[:steps]
        return stamps, first

    @property
    def surplus(self) -> int:
        """/odom stamps read with the episode that are neither its steps nor the readings after
        its last command."""
        read = len(np.unique(self.odom.stamps[: self.odom.n]))
        return max(0, read - len(self.step_rows()[0]) - (self.steps is not None))

    def result(self, bin_index: BinIndex, metadata: dict[str, Any]) -> TrialArrays:
        stamps, first = self.step_rows()
        odom = self.odom.values[: self.odom.n][first] if self.odom.values is not None else None
        if odom is None:
            odom = np.empty((0, 5))
        pose = odom[:, :3]
        end = self.end or {}
        if "reward_sequence" in end:
            sequence = [int(a) for a in end["reward_sequence"]]
        else:
            sequence = [
                int(e["arm"])
                for e in self.events
                if e.get("event") == "reward" and not e.get("repeat") and "arm" in e
            ]

        def summary(key: str, kind: type) -> Any:
            return kind(end[key]) if end.get(key) is not None else None

        def sensor(topic: str, width: int) -> np.ndarray:
            return self.sensors[topic].aligned(stamps, width)

        return TrialArrays(
            seed=int(self.seed) if self.seed is not None else None,
            time=(stamps - stamps[0]) / 1e9 if len(stamps) else np.empty(0),
            stamp_ns=stamps,
            pose=pose,
            twist=odom[:, 3:5],
            bin=(
                np.asarray(bin_index(pose[:, :2]), dtype=np.int64)
                if len(stamps)
                else np.empty(0, dtype=np.int64)
            ),
            activity=self.activity.aligned(stamps, tp.N_NEURONS),
            wheel=self.wheel.aligned(stamps, 2),
            ranges=np.hstack([sensor(t, 1) for t in tp.RANGE_TOPICS]),
            accel=sensor(tp.IMU_TOPIC, 3),
            grey=sensor(tp.CAMERA_TOPIC, CAMERA_WIDTH * CAMERA_HEIGHT).reshape(
                -1, CAMERA_HEIGHT, CAMERA_WIDTH
            ),
            events=self.events,
            reward_sequence=sequence,
            fitness=summary("fitness", float),
            rewards=summary("rewards", int),
            repeats=summary("repeats", int),
            reward_visits=summary("reward_visits", int),
            routes_completed=summary("routes_completed", int),
            complete=self.end is not None,
            truncated=self.truncated,
            source=str(self.source),
            metadata=metadata,
        )


class _EpisodeSplitter:
    """Cuts a bag's message stream into episodes at ``episode_start`` events.

    /odom defines an episode's steps: from its episode_start up to its episode_end, at most as
    many as the episode_end's ``steps`` (its commands; see ``tmaze_study.demo``). The live
    simulator also publishes the readings after the last command, which no command answers: at
    the end's log time, so they may be recorded just before or just after episode_end; either
    way they are read and then dropped. An episode_start shares its log time with its first
    readings, which a recorder may have received first: an episode_start with a ``stamp_ns``
    takes over the rows read before it that are stamped at or after that time. The controller's
    messages answer a sensor stamp and may arrive after the sim has moved on, so one older than
    the current episode's first step still goes to the previous episode; rows are then matched
    by header stamp. Messages before the first episode_start belong to no episode. An
    episode_start with the stamp and seed of the current episode's is the simulator announcing
    it again to a subscriber that joined late: the same episode goes on. A message that cannot
    be part of a trial (an event that is not one, a command or activity of the wrong size, an
    unreadable image) raises BagError, and the reader skips it.
    """

    def __init__(self) -> None:
        self.episodes: list[_Episode] = []
        self._prologue = _Episode({}, Path())  # rows before the first episode_start

    @property
    def orphans(self) -> int:
        """/odom stamps outside every episode: before the first start, or after an end."""
        before = len(np.unique(self._prologue.odom.stamps[: self._prologue.odom.n]))
        return before + sum(e.surplus for e in self.episodes)

    def reconstruct(self, source: Path) -> bool:
        """Make the messages read before any episode_start one episode, its events those of the
        task's rules replayed over its /odom path (tmaze_sim.offline: what the simulator would
        have announced; the path must be in the maze's frame); whether there was a path. Its
        last /odom row counts as the readings after the last command, as in a recording."""
        from tmaze_sim.offline import replay_task

        rows = self._prologue
        stamps, first = np.unique(rows.odom.stamps[: rows.odom.n], return_index=True)
        values = rows.odom.values
        if not len(stamps) or values is None:  # values is None exactly while no row is kept
            return False
        poses = values[: rows.odom.n][first][:, :3]
        replay = replay_task(poses, seed=None, max_steps=max(len(poses) - 1, 1))
        start = {**replay.events[0], "stamp_ns": int(stamps[0])}
        episode = _Episode(start, source)
        episode.claim(rows, int(stamps[0]))
        episode.events += replay.events[1:]
        episode.end = replay.events[-1]
        episode.odom_at_end = episode.odom.n
        self.episodes.append(episode)
        self._prologue = _Episode({}, Path())
        return True

    def add(self, topic: str, msg: Any, source: Path) -> None:
        current = self.episodes[-1] if self.episodes else self._prologue
        if topic == tp.EVENTS_TOPIC:
            try:
                event = parse_event(msg.data)
            except EventError as exc:
                raise BagError(f"a {topic} message that is not an event: {exc}") from None
            if event.get("event") == "episode_start":
                start = count_field(event, "stamp_ns")
                if self.episodes and start is not None and _same_start(current.events[0], event):
                    return  # announced again to a late subscriber
                episode = _Episode(event, source)
                if start is not None:
                    episode.claim(current, start)
                self.episodes.append(episode)
            elif self.episodes:
                current.events.append(event)
                if event.get("event") == "episode_end" and current.end is None:
                    current.end = event
                    current.odom_at_end = current.odom.n
            return
        stamp = _stamp_ns(msg.header)
        where = f"{source} {topic}"
        if topic == tp.ODOM_TOPIC:
            p = msg.pose.pose
            q = p.orientation
            yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
            t = msg.twist.twist
            current.odom.append(
                stamp, np.array([p.position.x, p.position.y, yaw, t.linear.x, t.angular.z]), where
            )
            return
        if topic in _SENSOR_ROWS:  # published with /odom, so split into episodes like it
            current.sensors[topic].append(stamp, _SENSOR_ROWS[topic](msg), where)
            return
        episode = current
        first = current.first_stamp
        if len(self.episodes) > 1 and (first is None or stamp < first):
            episode = self.episodes[-2]
        values, width = (
            (msg.position, tp.N_NEURONS) if topic == tp.ACTIVITY_TOPIC else (msg.velocity, 2)
        )
        if len(values) != width:
            raise BagError(f"{topic} with {len(values)} values, a trial's have {width}")
        (episode.activity if topic == tp.ACTIVITY_TOPIC else episode.wheel).append(
            stamp, values, where
        )


def _same_start(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    return a.get("stamp_ns") == b.get("stamp_ns") and a.get("seed") == b.get("seed")


def _not_a_trial(episode: _Episode) -> str | None:
    """Why an episode read from a bag is not a trial, or None if it is one."""
    start, first = count_field(episode.events[0], "stamp_ns"), episode.first_stamp
    if first is None:
        return "no /odom message after its episode_start"
    if start is not None and first > start:
        return (
            f"its readings begin {first - start} ns after its episode_start: the recording "
            "began after the episode did"
        )
    return None


def _maze_bin_index(xy: np.ndarray) -> np.ndarray:
    # Imported on first use: reading a bag needs the maze only for its bins.
    from tmaze_sim.maze import DEFAULT_MAZE

    return DEFAULT_MAZE.bin_index(xy)


def _decode_custom_data(custom: Mapping[str, Any] | None) -> dict[str, Any]:
    """custom_data values are strings; tmaze writes JSON, other tools may not."""
    decoded: dict[str, Any] = {}
    for key, value in (custom or {}).items():
        try:
            decoded[str(key)] = json.loads(value)
        except (TypeError, json.JSONDecodeError, RecursionError):
            decoded[str(key)] = value
    return decoded


def _split_index(bag: Path, file: Path) -> int | None:
    """N of a file named as rosbag2 names the files of a split bag, ``<bag>_<N>.mcap``."""
    prefix = f"{bag.name}_"
    number = file.stem[len(prefix) :] if file.stem.startswith(prefix) else ""
    return int(number) if number.isdigit() else None


def bag_files(path: Path) -> tuple[list[Path], dict[str, Any]]:
    """The .mcap files of a bag (directory or single file) in order, and its custom_data.

    A bag directory's files are those its metadata.yaml lists, followed by any that continue
    their numbering (``<bag>_<N>.mcap`` past the last listed: a split its recorder had not yet
    written into metadata.yaml); any other .mcap file beside them is not part of the bag and is
    not read, with a warning. Without a readable metadata.yaml, every .mcap file, by split number
    then name."""
    if path.is_file():
        return [path], {}
    if not path.is_dir():
        raise BagError(f"{path}: no such bag")
    listed: list[Path] = []
    custom: dict[str, Any] = {}
    meta = path / METADATA_FILE
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            listed = [path / Path(p).name for p in info["relative_file_paths"]]
            custom = _decode_custom_data(info.get("custom_data"))
        except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as exc:
            _log.warning("%s: unreadable (%s); reading the .mcap files beside it", meta, exc)
        if missing := [p.name for p in listed if not p.exists()]:
            raise BagError(f"{path}: {METADATA_FILE} lists missing files {missing}")

    def split_order(file: Path) -> tuple[float, str]:
        n = _split_index(path, file)
        return (n if n is not None else math.inf, file.name)

    unlisted = sorted((p for p in path.glob("*.mcap") if p not in listed), key=split_order)
    extra = unlisted
    if listed:
        numbers = [n for n in (_split_index(path, p) for p in listed) if n is not None]
        last = max(numbers, default=-1)
        extra = [p for p in unlisted if (_split_index(path, p) or -1) > last]
        if strays := [p.name for p in unlisted if p not in extra]:
            _log.warning(
                "%s: %s not listed in %s: not part of this bag, not read (move it into a bag "
                "of its own to read it)",
                path,
                ", ".join(strays),
                METADATA_FILE,
            )
    files = listed + extra
    if not files:
        raise BagError(f"{path}: no .mcap file in this bag directory")
    return files, custom


def check_playable(path: str | os.PathLike[str]) -> None:
    """BagError unless rosbags, as a player reads it, opens the bag at ``path`` (a rosbag2
    directory or a .mcap file) and each of its files' chunks is within the decompression bound
    (`check_chunks`): what `tmaze replay` checks before it plays a message, since rosbags
    inflates chunks whole and refuses a bag in its own error types."""
    path = Path(path)
    files, _ = bag_files(path)
    for file in files:
        check_chunks(file)
    try:
        with Reader(path) as reader:
            reader.connections  # noqa: B018  (opened: its metadata and summary read)
    except (ReaderError, OSError) as exc:
        raise BagError(f"{path}: not a bag rosbags can play: {exc}") from None
    except Exception as exc:  # rosbags' parsers raise what they meet (KeyError, TypeError...)
        raise BagError(f"{path}: not a bag rosbags can play: {type(exc).__name__}: {exc}") from None


def read_bag(
    path: str | os.PathLike[str], *, bin_index: BinIndex | None = None, namespace: str = ""
) -> list[TrialArrays]:
    """Read the episodes of one bag (a rosbag2 directory or a single .mcap file).

    ``bin_index`` maps (T, 2) positions to analysis bins; the default is
    ``tmaze_sim.maze.DEFAULT_MAZE.bin_index``. Memory stays proportional to the episodes' arrays:
    only /odom, the sensors, /rnn/activity, /wheel_velocities and /task/events are decoded, one
    at a time. ``namespace`` (e.g. ``/robot1``): read the topics under it (``/robot1/odom``...),
    as a recorder in that namespace records them. A bag without task events (a real robot's, or
    one that did not record them) is read as one episode whose events are the task's rules
    replayed over its /odom path (`_EpisodeSplitter.reconstruct`).
    """
    path = Path(path)
    files, custom = bag_files(path)
    ts = typestore()
    splitter = _EpisodeSplitter()
    skipped: list[str] = []
    prefix = "/" + namespace.strip("/") if namespace.strip("/") else ""
    wanted = frozenset(prefix + t for t in _READ_TOPICS)
    driver_camera = prefix + DRIVER_CAMERA_TOPIC
    for file in files:
        # a real robot's images, recorded under the remap the controller reads them through
        topics = wanted | {driver_camera} if _has_driver_camera(file, prefix) else wanted
        messages = _RawMessages(file, topics, empty_ok=len(files) > 1 and file == files[-1])
        for topic, msgtype, data in messages:
            topic = tp.CAMERA_TOPIC if topic == driver_camera else topic[len(prefix) :]
            expected = TOPICS[topic].msgtype
            if msgtype != expected:
                raise BagError(f"{file}: {topic} has type {msgtype!r}, expected {expected!r}")
            try:
                msg = ts.deserialize_cdr(data, msgtype)
            except Exception as exc:  # rosbags' SerdeError and the struct errors beneath it
                raise BagError(f"{file}: undecodable {topic} message: {exc}") from exc
            try:
                splitter.add(topic, msg, file)
            except (BagError, ValueError) as exc:  # one bad message, not a bad bag
                skipped.append(str(exc))
        if messages.truncated and splitter.episodes:
            splitter.episodes[-1].truncated = True
    if not splitter.episodes and splitter.reconstruct(files[0]):
        _log.warning(
            "%s: no task events: one episode, its laps, rewards and routes reconstructed from "
            "/odom with the task's rules, its odometry taken to be in the maze's frame (a real "
            "robot's driver counts odometry from where it was switched on: that point and "
            "heading are taken as the maze frame's origin and x axis)",
            path,
        )
    if skipped:
        _log.warning(
            "%s: skipped %d messages that cannot be part of a trial (the first: %s)",
            path,
            len(skipped),
            skipped[0],
        )
    if splitter.orphans:
        _log.warning(
            "%s: %d /odom messages lie outside every episode (no episode_start before them: the "
            "recording began mid-episode, or after an episode_end); they are not read",
            path,
            splitter.orphans,
        )
    bins = bin_index if bin_index is not None else _maze_bin_index
    trials = []
    for episode in splitter.episodes:
        why = _not_a_trial(episode)
        if why is None:
            try:
                trials.append(episode.result(bins, custom))
                continue
            except (TypeError, ValueError) as exc:  # fields of its episode_end that are no numbers
                why = f"its episode_end cannot be read ({exc})"
        _log.warning("%s: the episode starting %s is not a trial: %s", path, episode.events[0], why)
    if gaps := _gaps(trials, prefix):
        _log.warning(
            "%s: %s; the analyses see NaN there (nothing is filled in)", path, "; ".join(gaps)
        )
    return trials


def _gaps(trials: list[TrialArrays], prefix: str = "") -> list[str]:
    """Per topic the analyses read: in how many episodes it is missing, and in how many steps
    of the others a value is NaN (a missing message, or a NaN in one)."""
    fields = {
        tp.ODOM_TOPIC: lambda t: np.hstack([t.pose, t.twist]),
        tp.ACTIVITY_TOPIC: lambda t: t.activity,
        tp.WHEEL_TOPIC: lambda t: t.wheel,
        "/ps0../ps7": lambda t: t.ranges,
        tp.IMU_TOPIC: lambda t: t.accel,
        tp.CAMERA_TOPIC: lambda t: t.grey,
    }
    gaps = []
    for topic, values in fields.items():
        missing = steps = nan_steps = 0
        for trial in trials:
            if not trial.n_steps:
                continue
            nan = np.isnan(values(trial).reshape(trial.n_steps, -1)).any(axis=1)
            if nan.all():
                missing += 1
            else:
                steps += trial.n_steps
                nan_steps += int(nan.sum())
        name = prefix + topic
        if missing:
            gaps.append(f"{name} missing in {missing} of {len(trials)} episode(s)")
        if nan_steps:
            gaps.append(f"{name} NaN in {nan_steps} of {steps} steps")
    return gaps


def is_bag(path: Path) -> bool:
    """A .mcap file, a directory with metadata.yaml, or a directory of .mcap files that holds no
    bag directories (with them, it is a directory of bags: see `bags_in`)."""
    if path.is_file():
        return path.suffix == ".mcap"
    if not path.is_dir():
        return False
    if (path / METADATA_FILE).exists():
        return True
    return any(path.glob("*.mcap")) and not _bag_subdirectories(path)


def _bag_subdirectories(path: Path) -> list[Path]:
    return [
        d
        for d in sorted(path.iterdir())
        if d.is_dir() and ((d / METADATA_FILE).exists() or any(d.glob("*.mcap")))
    ]


def bags_in(path: Path) -> list[Path]:
    """The bags a path names: itself if it is a bag (`is_bag`), else its subdirectories that are
    bags, in name order; .mcap files loose beside them are no trial of any, and are not read,
    with a warning."""
    if is_bag(path):
        return [path]
    if not path.is_dir():
        raise BagError(f"{path}: no such bag or directory")
    bags = _bag_subdirectories(path)
    if not bags:
        raise BagError(f"{path}: neither a bag nor a directory of bags")
    if loose := sorted(p.name for p in path.glob("*.mcap")):
        _log.warning(
            "%s: %s beside its bag directories: in no bag, not read (move it into a bag "
            "directory of its own to read it)",
            path,
            ", ".join(loose),
        )
    return bags


def read_bags(
    paths_or_dirs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    *,
    bin_index: BinIndex | None = None,
    namespace: str = "",
) -> list[TrialArrays]:
    """Read the episodes of several bags; a directory that is not a bag contributes each of its
    subdirectories that is one (holding metadata.yaml or a .mcap file), in name order; the
    topics under ``namespace`` (see `read_bag`)."""
    if isinstance(paths_or_dirs, str | os.PathLike):
        paths_or_dirs = [paths_or_dirs]
    trials: list[TrialArrays] = []
    for path in map(Path, paths_or_dirs):
        for bag in bags_in(path):
            trials.extend(read_bag(bag, bin_index=bin_index, namespace=namespace))
    return trials
