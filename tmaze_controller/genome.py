"""Genome layout, validation and storage (docs/design.md §6.3).

A genome is 7150 float64 values: W_xr (91 x 50, row-major), then W_rr (50 x 50, row-major; its
diagonal is carried but unused), then W_ry (50 x 2). Files are `.npy` (no pickle) or `.json`.
"""

import hashlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from tmaze_sim.errors import UserError
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH, N_ACCEL, N_IR

N_INPUTS = N_IR + N_ACCEL + CAMERA_WIDTH * CAMERA_HEIGHT  # 91: the sensors' values
N_NEURONS = 50
N_OUTPUTS = 2
W_XR_SIZE = N_INPUTS * N_NEURONS
W_RR_SIZE = N_NEURONS * N_NEURONS
W_RY_SIZE = N_NEURONS * N_OUTPUTS
GENOME_LENGTH = W_XR_SIZE + W_RR_SIZE + W_RY_SIZE

LAYOUT_TEXT = (
    f"W_xr {N_INPUTS}x{N_NEURONS} + W_rr {N_NEURONS}x{N_NEURONS} + W_ry {N_NEURONS}x{N_OUTPUTS}"
)
JSON_FORMAT = "tmaze-genome"
JSON_VERSION = 1
JSON_LAYOUT = {
    "order": "row-major",
    "blocks": [
        {"name": "W_xr", "shape": [N_INPUTS, N_NEURONS]},
        {"name": "W_rr", "shape": [N_NEURONS, N_NEURONS], "diagonal": "unused"},
        {"name": "W_ry", "shape": [N_NEURONS, N_OUTPUTS]},
    ],
}
SUFFIXES = (".npy", ".json")


class GenomeError(UserError):
    """A genome (or genome file) that does not match the layout of docs/design.md §6.3."""


def _as_float_array(values: object) -> np.ndarray:
    """Convert to a float64 array, refusing what cannot be read as real numbers."""
    # numpy would drop the imaginary parts with a mere warning; iscomplexobj reads any object
    # (as np.asarray does), its stub only array-likes: a non-number is refused just below
    if np.iscomplexobj(values):  # type: ignore[arg-type]
        raise GenomeError("not a real-valued genome: it holds complex numbers")
    try:
        return np.array(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as error:  # OverflowError: an int past 1e308
        raise GenomeError(f"genome must be numbers, got {type(values).__name__}: {error}") from None


def _check_finite(array: np.ndarray) -> None:
    """Refuse NaN or infinite genes, naming the first one."""
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        where = index[0] if len(index) == 1 else index
        raise GenomeError(
            f"genome values must be finite, got {array[index]} at index {where} "
            f"({len(bad)} non-finite value(s) in all)"
        )


def validate_genome(values: object) -> np.ndarray:
    """Return `values` as a fresh 1-D float64 array of GENOME_LENGTH finite values, or raise."""
    array = _as_float_array(values)
    if array.ndim != 1 or array.size != GENOME_LENGTH:
        got = f"{array.size}" if array.ndim == 1 else f"an array of shape {array.shape}"
        raise GenomeError(f"genome must have {GENOME_LENGTH} values ({LAYOUT_TEXT}), got {got}")
    _check_finite(array)
    return array


def validate_genomes(values: object) -> np.ndarray:
    """Return `values` as a fresh (N, GENOME_LENGTH) float64 array of finite values, or raise."""
    array = _as_float_array(values)
    if array.ndim != 2 or array.shape[1] != GENOME_LENGTH or array.shape[0] == 0:
        raise GenomeError(
            f"genomes must be an (N, {GENOME_LENGTH}) array, N >= 1 ({LAYOUT_TEXT} per row), "
            f"got shape {array.shape}"
        )
    _check_finite(array)
    return array


def _suffix(path: Path) -> str:
    """The file's lower-case suffix, refusing what is neither .npy nor .json."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise GenomeError(f"genome file {path} must end in .npy or .json, got {suffix or 'none'!r}")
    return suffix


def _atomic_write(path: Path, data: bytes) -> None:
    """Write via a temporary file and a rename: a node hot-loading `path` never sees half a file."""
    descriptor, temporary = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"
    )
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
        os.chmod(temporary, 0o644)  # mkstemp's 0600 would hide the genome from other users
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def save_genome(path: str | os.PathLike, genome: object) -> Path:
    """Validate `genome` and write it to `path` (.npy or .json); return the path."""
    path = Path(path)
    suffix = _suffix(path)
    array = validate_genome(genome)
    if suffix == ".npy":
        buffer = io.BytesIO()
        np.save(buffer, array, allow_pickle=False)
        _atomic_write(path, buffer.getvalue())
    else:
        document = {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "layout": JSON_LAYOUT,
            "genome": array.tolist(),  # repr-exact floats: a round trip is bit-for-bit
        }
        _atomic_write(path, json.dumps(document).encode())
    return path


def _genome_from_json(path: Path) -> object:
    """The genome list of a tmaze-genome JSON document, checking its header."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as error:  # not UTF-8, not JSON, an integer past Python's digit limit
        raise GenomeError(f"genome file {path} is not valid JSON: {error}") from None
    except RecursionError:  # arrays or objects nested thousands deep: no genome is
        raise GenomeError(f"genome file {path} is nested too deep to be a genome") from None
    if not isinstance(document, dict) or document.get("format") != JSON_FORMAT:
        raise GenomeError(
            f'genome file {path} must be a JSON object with "format": "{JSON_FORMAT}"'
        )
    if document.get("version") != JSON_VERSION:
        raise GenomeError(
            f"genome file {path} has version {document.get('version')!r}, expected {JSON_VERSION}"
        )
    if document.get("layout", JSON_LAYOUT) != JSON_LAYOUT:
        raise GenomeError(f"genome file {path} declares a layout other than {LAYOUT_TEXT}")
    if "genome" not in document:
        raise GenomeError(f'genome file {path} has no "genome" list')
    genome = document["genome"]
    # numpy would read "0.1" as a number; a genome file holds numbers (as a .npy one must)
    if isinstance(genome, list) and not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in genome
    ):
        raise GenomeError(f'genome file {path}: its "genome" list must hold numbers only')
    return genome


# dtype kinds of a real-valued genome: floating point, signed and unsigned integers
_REAL_KINDS = "fiu"


def _genome_from_npy(path: Path) -> object:
    """The array stored in a .npy file, never unpickling: its header is read first, and only
    a file of real numbers is loaded (numpy's own message for anything else is about pickles)."""
    try:
        with path.open("rb") as stream:
            if stream.read(6) != b"\x93NUMPY":
                raise GenomeError(
                    f"genome file {path} is not a .npy file (no NumPy header); save genomes "
                    "with numpy.save or tmaze_controller.genome.save_genome"
                )
            stream.seek(0)
            version = np.lib.format.read_magic(stream)
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape, _, dtype = read_header(stream)
        if math.prod(shape) != GENOME_LENGTH:  # before numpy allocates what the header declares
            raise GenomeError(
                f"genome file {path}: genome must have {GENOME_LENGTH} values ({LAYOUT_TEXT}), "
                f"its header declares an array of shape {shape}"
            )
        if dtype.kind not in _REAL_KINDS or dtype.hasobject:
            raise GenomeError(
                f"genome file {path} is not a real-valued genome: its values are {dtype} "
                f"({_DTYPE_KINDS.get(dtype.kind, 'not numbers')}); a genome is "
                f"{GENOME_LENGTH} float64 values"
            )
        return np.load(path, allow_pickle=False)
    except GenomeError:
        raise
    except (ValueError, OSError, EOFError) as error:
        raise GenomeError(f"genome file {path} is not a readable .npy array: {error}") from None


_DTYPE_KINDS = {
    "c": "complex numbers",
    "U": "text",
    "S": "bytes",
    "O": "Python objects",
    "b": "booleans",
}


def load_genome(path: str | os.PathLike) -> np.ndarray:
    """Read and validate one genome from a .npy or .json file."""
    path = Path(path)
    suffix = _suffix(path)
    if not path.is_file():
        raise GenomeError(f"genome file {path} does not exist (or is not a file)")
    values = _genome_from_npy(path) if suffix == ".npy" else _genome_from_json(path)
    try:
        return validate_genome(values)
    except GenomeError as error:
        raise GenomeError(f"genome file {path}: {error}") from None


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file, to tie a bag to the exact genome that produced it."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
