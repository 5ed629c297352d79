"""Evolution checkpoints: ``checkpoint-<hash>.npz`` (arrays) + ``checkpoint.json`` (the rest).

No pickle: arrays are read with allow_pickle=False and the rest is plain JSON, so a checkpoint
from an untrusted source cannot run code. ``checkpoint.json`` is the commit record: it names its
arrays file (named by its content's SHA-256, which it also records, so a torn or corrupt pair is
detected instead of silently mixed). Saving keeps the one before as ``checkpoint.prev.json``
(with its arrays), so a corrupt latest checkpoint falls back one generation, with a warning.

The record is whole or refused: ``checkpoint.json`` carries the SHA-256 of its own content (its
format, the arrays' name and hash, the configuration and the caller's state, as canonical
JSON), so a hand-edited ``generation`` or ``best_fitness`` is detected like a torn file, and the
previous checkpoint is used instead. (A hash detects an edit or a corruption, not a forger, who
can recompute it; version-1 records, written before the hash, load without that check.) A state
the caller cannot rebuild from (``load_checkpoint``'s ``check``: a field missing or of the wrong
type) counts as corrupt too.

Every file is written to a temporary file and moved into place with os.replace, so a process
killed at any moment leaves the old file or the new one, never half a file. A kill during a
write leaves its ``.NAME.*.tmp``; the next save, and a resume, remove it. Checkpoints written
before the arrays file was named (``checkpoint.npz``) still load.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sys
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_sim.errors import UserError

ARRAYS_FILE = "checkpoint.npz"  # the arrays of a checkpoint whose JSON names no arrays file
META_FILE = "checkpoint.json"
PREVIOUS_META_FILE = "checkpoint.prev.json"
_ARRAYS_PATTERN = "checkpoint-*.npz"
TEMPORARY_PATTERN = ".*.tmp"
FORMAT = "tmaze-evolution-checkpoint"
VERSION = 2  # 2: the record's own SHA-256 (record_sha256)
_READABLE_VERSIONS = (1, 2)
_RECORD_HASH = "record_sha256"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, corrupt or inconsistent."""


class ConfigMismatchError(CheckpointError):
    """A checkpoint (or run directory) belongs to a different configuration."""


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: the run configuration, the caller's state and its arrays."""

    config: dict[str, Any]
    state: dict[str, Any]
    arrays: dict[str, np.ndarray]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write data to path via a temporary file in the same directory and os.replace."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide results from other users
        os.replace(tmp, path)
    except BaseException:
        # BaseException: a KeyboardInterrupt mid-write must not leave temporary files behind.
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_temporaries(directory: Path) -> list[Path]:
    """Delete what atomic writes killed mid-way left in directory (``.NAME.*.tmp``)."""
    removed = [p for p in Path(directory).glob(TEMPORARY_PATTERN) if p.is_file()]
    for p in removed:
        p.unlink(missing_ok=True)
    return removed


def _record_sha256(meta: Mapping[str, Any]) -> str:
    """SHA-256 of a record's content but its own hash, as canonical JSON (sorted keys)."""
    content = {k: v for k, v in meta.items() if k != _RECORD_HASH}
    canonical = json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()


def json_bytes(obj: Any) -> bytes:
    """Strict JSON (NaN and infinity refused: they are not JSON), indented for humans."""
    return (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode()


def read_json(path: Path) -> Any:
    """A JSON file's content; a UserError where it is not JSON (not UTF-8, malformed, an integer
    past Python's digit limit, or nested too deep for the parser: json raises RecursionError for
    that, and any file may hold it)."""
    try:
        return json.loads(Path(path).read_text())
    except RecursionError:
        raise UserError(f"{path}: JSON nested too deep (not a file tmaze writes)") from None
    except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError among them
        raise UserError(f"{path}: not JSON tmaze can read: {exc}") from None


def config_differences(stored: Mapping[str, Any], expected: Mapping[str, Any]) -> list[str]:
    """Keys whose values differ between two configurations (missing keys count), sorted; the
    keys of nested sections are dotted ("ga.population")."""
    # A JSON round trip makes tuples lists and keys strings, as they are once stored.
    a, b = _flat(stored), _flat(json.loads(json.dumps(dict(expected))))
    missing = object()
    return sorted(key for key in set(a) | set(b) if a.get(key, missing) != b.get(key, missing))


def describe_differences(stored: Mapping[str, Any], expected: Mapping[str, Any]) -> str:
    """'key: stored -> expected' for each differing key, for error messages."""
    a, b = _flat(stored), _flat(json.loads(json.dumps(dict(expected))))
    return ", ".join(
        f"{key}: {a.get(key, '<absent>')!r} -> {b.get(key, '<absent>')!r}"
        for key in config_differences(stored, expected)
    )


def _flat(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The leaves of nested mappings under dotted keys."""
    out: dict[str, Any] = {}
    for key, value in config.items():
        if isinstance(value, Mapping):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def has_checkpoint(run_dir: Path) -> bool:
    """Whether run_dir holds a checkpoint, the latest or the previous one (their JSON files are
    the commit records)."""
    return any((Path(run_dir) / name).is_file() for name in (META_FILE, PREVIOUS_META_FILE))


def save_checkpoint(
    run_dir: Path,
    config: Mapping[str, Any],
    state: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
) -> None:
    """Write the arrays, keep the current checkpoint as the previous one, then commit the new
    one (config and JSON-able state) to checkpoint.json; arrays no record names are deleted."""
    run_dir = Path(run_dir)
    remove_temporaries(run_dir)
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **{k: np.asarray(v) for k, v in arrays.items()})
    npz = buffer.getvalue()
    sha = hashlib.sha256(npz).hexdigest()
    arrays_file = f"checkpoint-{sha[:16]}.npz"
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "arrays_file": arrays_file,
        "arrays_sha256": sha,
        "config": dict(config),
        "state": dict(state),
    }
    # A JSON round trip first: the hash is of what a reader will load (tuples as lists ...).
    meta = json.loads(json.dumps(meta, allow_nan=False))
    meta[_RECORD_HASH] = _record_sha256(meta)
    # Encode before writing anything, so that a non-serialisable state leaves the old pair intact.
    meta_bytes = json_bytes(meta)
    atomic_write_bytes(run_dir / arrays_file, npz)
    latest = run_dir / META_FILE
    try:
        _read_meta(latest)
    except CheckpointError:
        pass  # none yet, or corrupt: the previous one stays what it is
    else:
        atomic_write_bytes(run_dir / PREVIOUS_META_FILE, latest.read_bytes())
    atomic_write_bytes(latest, meta_bytes)
    named = {_arrays_name(run_dir / m) for m in (META_FILE, PREVIOUS_META_FILE)}
    for old in [*run_dir.glob(_ARRAYS_PATTERN), run_dir / ARRAYS_FILE]:
        if old.name not in named:
            old.unlink(missing_ok=True)


def _arrays_name(meta_path: Path) -> str | None:
    try:
        return _read_meta(meta_path).get("arrays_file", ARRAYS_FILE)
    except CheckpointError:
        return None


def load_checkpoint(
    run_dir: Path,
    expected_config: Mapping[str, Any],
    migrate: Callable[[Mapping[str, Any]], dict[str, Any]] = dict,
    check: Callable[[Checkpoint], object] | None = None,
) -> Checkpoint:
    """Load the checkpoint in run_dir, refusing one written for a different configuration.

    migrate turns the stored configuration into the form of expected_config (a checkpoint
    written by an earlier version may store another); the loaded Checkpoint holds its result.
    check, if given, rebuilds the caller's objects from a loaded checkpoint: a KeyError,
    TypeError, ValueError, AttributeError or IndexError it raises makes that checkpoint corrupt.
    A latest checkpoint that is missing or corrupt (edited by hand included) falls back to the
    previous one, with a warning on stderr; CheckpointError if neither can be used."""
    run_dir = Path(run_dir)
    try:
        return _load(run_dir / META_FILE, expected_config, migrate, check)
    except ConfigMismatchError:
        raise
    except CheckpointError as latest:
        afresh = f"Move {run_dir} away (or delete it) to start this run afresh"
        previous = run_dir / PREVIOUS_META_FILE
        if not previous.is_file():
            raise CheckpointError(f"{latest}; no previous checkpoint either. {afresh}") from latest
        try:
            checkpoint = _load(previous, expected_config, migrate, check)
        except CheckpointError as exc:
            raise CheckpointError(
                f"{latest}; and the previous checkpoint cannot be used either: {exc}. {afresh}"
            ) from exc
        print(
            f"warning: {latest}; resuming from the previous checkpoint, {previous.name} "
            "(one generation earlier)",
            file=sys.stderr,
        )
        return checkpoint


def _load(
    meta_path: Path,
    expected_config: Mapping[str, Any],
    migrate: Callable[[Mapping[str, Any]], dict[str, Any]],
    check: Callable[[Checkpoint], object] | None = None,
) -> Checkpoint:
    meta = _read_meta(meta_path)
    npz_path = meta_path.parent / Path(str(meta.get("arrays_file", ARRAYS_FILE))).name
    try:
        config = migrate(meta["config"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"corrupt checkpoint file {meta_path}: its config: {exc!r}") from None
    if config_differences(config, expected_config):
        raise ConfigMismatchError(
            f"checkpoint {meta_path} was written for a different configuration; differing keys: "
            f"{describe_differences(config, expected_config)}. Resume with the original "
            "configuration, or start the new one in another output directory."
        )
    try:
        npz = npz_path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint arrays {npz_path}: {exc}") from exc
    if hashlib.sha256(npz).hexdigest() != meta["arrays_sha256"]:
        raise CheckpointError(
            f"checkpoint arrays {npz_path} do not match {meta_path} (corrupt, or a write was "
            "interrupted between the two files)"
        )
    try:
        with np.load(io.BytesIO(npz), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"corrupt checkpoint arrays {npz_path}: {exc}") from exc
    checkpoint = Checkpoint(config=config, state=meta["state"], arrays=arrays)
    if check is not None:
        try:
            check(checkpoint)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise CheckpointError(
                f"corrupt checkpoint file {meta_path}: its state cannot be used ({exc!r})"
            ) from None
    return checkpoint


def _read_meta(meta_path: Path) -> dict[str, Any]:
    try:
        meta = read_json(meta_path)
    except FileNotFoundError as exc:
        raise CheckpointError(f"no checkpoint: {meta_path} does not exist") from exc
    except (OSError, ValueError) as exc:  # not UTF-8, not JSON, nested too deep
        raise CheckpointError(f"corrupt checkpoint file {meta_path}: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path} is not a {FORMAT} file")
    if meta.get("version") not in _READABLE_VERSIONS:
        raise CheckpointError(
            f"{meta_path} has checkpoint version {meta.get('version')!r}; this code reads "
            f"{', '.join(map(str, _READABLE_VERSIONS))}"
        )
    for key in ("arrays_sha256", "config", "state"):
        if key not in meta:
            raise CheckpointError(f"corrupt checkpoint file {meta_path}: no {key!r}")
    if meta["version"] >= 2 and meta.get(_RECORD_HASH) != _record_sha256(meta):
        raise CheckpointError(
            f"{meta_path} was edited or is corrupt: its content does not match its {_RECORD_HASH}"
        )
    if not isinstance(meta["config"], dict) or not isinstance(meta["state"], dict):
        raise CheckpointError(f"corrupt checkpoint file {meta_path}: config or state no object")
    return meta
