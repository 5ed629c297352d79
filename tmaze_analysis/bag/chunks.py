"""Bounded decompression: a bag's chunks checked before any reader inflates one.

rosbags inflates a chunk whole with no limit, and trusts neither the chunk's declared size nor
anything else to bound it, so a chunk of 48 KB that inflates to 1.5 GB (a "zip bomb") would take
that much memory and minutes. `check_chunks` walks an MCAP file's records without decompressing
anything whole: each chunk's declared uncompressed size must be at most `MAX_CHUNK_BYTES`, and
its data is inflated in 1 MiB pieces, counted and dropped, to at most that bound (a chunk that
declares little and inflates to more is caught too); the summary's chunk indexes must point at
those chunks and declare no more. Memory stays at a piece, time at inflating the bound once.

tmaze's writer cuts chunks at 768 KiB (a message larger than that gets a chunk of its own); the
bound leaves room for a camera frame or two of any size a robot sends. (zstandard and lz4 are
mcap's own dependencies.)
"""

from __future__ import annotations

import io
import os
import struct
from pathlib import Path

import lz4.frame
import zstandard
from mcap.reader import make_reader

from tmaze_analysis.bag.writer import BagError

MAX_CHUNK_BYTES = 128 * 1024 * 1024
_PIECE = 1024 * 1024
_MAGIC = b"\x89MCAP0\r\n"
_CHUNK, _FOOTER = 0x06, 0x02
_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed_size, crc, compression length


def inflated_size(compression: str, data: bytes, limit: int) -> int:
    """How many bytes ``data`` inflates to, counted up to just past ``limit`` (then it stops);
    0 for a compression no reader supports (they refuse it themselves)."""
    if compression == "":
        return len(data)
    total = 0
    if compression == "zstd":
        with zstandard.ZstdDecompressor().stream_reader(
            io.BytesIO(data), read_across_frames=True
        ) as stream:
            while total <= limit and (piece := stream.read(_PIECE)):
                total += len(piece)
        return total
    if compression == "lz4":
        rest = data
        while rest and total <= limit:  # frame by frame
            frame = lz4.frame.LZ4FrameDecompressor()
            piece = frame.decompress(rest, max_length=_PIECE)
            total += len(piece)
            while not frame.eof and total <= limit:
                piece = frame.decompress(b"", max_length=_PIECE)
                if not piece:
                    break
                total += len(piece)
            if not frame.eof:
                break
            rest = frame.unused_data
        return total
    return 0


def check_chunks(file: Path, limit: int = MAX_CHUNK_BYTES) -> None:
    """BagError if a chunk of the MCAP ``file`` declares, or inflates to, more than ``limit``
    bytes, or the summary indexes a chunk that is not one of them or declares more. A file that
    is not MCAP, or ends mid-record, is left to the readers (they say what is wrong with it)."""
    chunks: dict[int, int] = {}
    with file.open("rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        if stream.read(len(_MAGIC)) != _MAGIC:
            return
        position = len(_MAGIC)
        while position + 9 <= size:
            stream.seek(position)
            opcode, length = struct.unpack("<BQ", stream.read(9))
            body = position + 9
            if length > size - body:  # cut short (a killed writer)
                break
            if opcode == _CHUNK:
                chunks[position] = _check_chunk(file, stream, position, length, limit)
            elif opcode == _FOOTER:
                break
            position = body + length
        stream.seek(0)
        try:
            summary = make_reader(stream).get_summary()
        except Exception:  # no footer or summary (a killed writer): nothing indexes the chunks
            summary = None
    for index in summary.chunk_indexes if summary is not None else []:
        declared = chunks.get(index.chunk_start_offset)
        if declared is None or index.uncompressed_size > limit:
            raise BagError(
                f"{file}: its summary indexes a chunk at byte {index.chunk_start_offset} of "
                f"{index.uncompressed_size} bytes that is not one of its chunks of at most "
                f"{limit} bytes; refused unread"
            )


def _check_chunk(
    file: Path, stream: io.BufferedReader, position: int, length: int, limit: int
) -> int:
    """The declared uncompressed size of the chunk record at ``position`` (the stream is just
    past its opcode and length), checked against ``limit``."""
    fixed = stream.read(_CHUNK_FIXED.size)
    if len(fixed) < _CHUNK_FIXED.size:
        return 0
    _, _, declared, _, name_length = _CHUNK_FIXED.unpack(fixed)
    compression = stream.read(min(name_length, length)).decode("utf-8", "replace")
    if declared > limit:
        raise BagError(
            f"{file}: the chunk at byte {position} declares {declared} bytes uncompressed, more "
            f"than the {limit} a chunk may hold; refused unread"
        )
    (data_length,) = struct.unpack("<Q", stream.read(8).rjust(8, b"\0"))
    data = stream.read(min(data_length, length))
    try:
        inflated = inflated_size(compression, data, limit)
    except (zstandard.ZstdError, RuntimeError) as exc:  # lz4 raises RuntimeError
        raise BagError(f"{file}: the chunk at byte {position} is corrupt: {exc}") from None
    if inflated > limit:
        raise BagError(
            f"{file}: the chunk at byte {position} ({len(data)} bytes of {compression}) inflates "
            f"to more than {limit} bytes (it declares {declared}); refused unread"
        )
    return declared
