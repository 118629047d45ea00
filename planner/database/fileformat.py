"""The database file: layout, checksums, atomic writing, and memory-mapped reading.

File layout (little-endian)::

    0   8 bytes  magic b"HPCFGDB\\n"
    8   uint32   format version
    12  uint32   header length L
    16  16 bytes xxh3_128 digest of the header bytes
    32  L bytes  header JSON (DatabaseHeader fields + "arrays" + "checksum"), zero padded to
        data_offset = 32 + L rounded up to 4096
    data_offset  the arrays, each at a 64-byte aligned offset (relative to data_offset) given
        in the header: configs (N, 4) uint8, sub_start int64, A (n^2, 12) float64,
        b (n^2, 4) float64, offsets (2, N) int32, psi (N,) float64

Integrity: the header has its own digest; the data section is hashed with xxh3_128, streamed
in 16 MiB blocks over the memory map at load. A file whose size differs from the header's
layout is reported as truncated (or as having trailing bytes).

This module knows bytes and arrays, not robots: matching a file to a robot is
:mod:`planner.database.storage`'s job.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import xxhash

from planner.errors import DatabaseError, DatabaseMismatch

from .header import FORMAT_VERSION, DatabaseHeader

log = logging.getLogger(__name__)

MAGIC = b"HPCFGDB\n"
_PREAMBLE = struct.Struct("<8sII16s")
_DATA_ALIGN = 4096
_ARRAY_ALIGN = 64
_HASH_BLOCK = 16 << 20
ARRAY_NAMES = ("configs", "sub_start", "A", "b", "offsets", "psi")


def _align(x: int, a: int) -> int:
    return (x + a - 1) // a * a


def write_file(path: Path, header: DatabaseHeader, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``header`` and ``arrays`` (every name of :data:`ARRAY_NAMES`) to ``path``, atomically.

    The bytes go to a temporary file in ``path``'s folder, are flushed to disk, and the file is
    renamed over ``path`` (``os.replace``): a reader sees the old file or the new one, never a
    mix, and a process that memory-mapped the old file keeps its mapping unchanged.
    """
    arrays = {name: np.ascontiguousarray(arrays[name]) for name in ARRAY_NAMES}
    layout: dict[str, dict[str, Any]] = {}
    offset = 0
    for name in ARRAY_NAMES:
        a = arrays[name]
        offset = _align(offset, _ARRAY_ALIGN)
        layout[name] = {"offset": offset, "dtype": a.dtype.str, "shape": list(a.shape)}
        offset += a.nbytes
    data_bytes = offset

    def chunks():  # type: ignore[no-untyped-def]
        pos = 0
        for name in ARRAY_NAMES:
            start = layout[name]["offset"]
            if start > pos:
                yield bytes(start - pos)
            buf = arrays[name].reshape(-1).view(np.uint8).data
            for i in range(0, len(buf), _HASH_BLOCK):
                yield buf[i : i + _HASH_BLOCK]
            pos = start + arrays[name].nbytes

    h = xxhash.xxh3_128()
    for c in chunks():
        h.update(c)
    meta = header.as_dict()
    meta["arrays"] = layout
    meta["data_bytes"] = data_bytes
    meta["checksum"] = {"algorithm": "xxh3_128", "digest": h.hexdigest()}
    text = json.dumps(meta, sort_keys=True).encode()
    data_offset = _align(_PREAMBLE.size + len(text), _DATA_ALIGN)

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(_PREAMBLE.pack(MAGIC, FORMAT_VERSION, len(text), xxhash.xxh3_128_digest(text)))
            f.write(text)
            f.write(bytes(data_offset - _PREAMBLE.size - len(text)))
            for c in chunks():
                f.write(c)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    log.info("saved configuration database %s (%d bytes)", path, data_offset + data_bytes)
    return path


def _read_header(path: Path, mm: np.ndarray) -> tuple[DatabaseHeader, dict, int]:
    size = mm.shape[0]
    if size < _PREAMBLE.size:
        raise DatabaseError(
            f"database {path} is truncated: {size} bytes, shorter than its {_PREAMBLE.size}-byte preamble"
        )
    magic, version, length, digest = _PREAMBLE.unpack(mm[: _PREAMBLE.size].tobytes())
    if magic != MAGIC:
        raise DatabaseError(
            f"{path} is not a hybrid-planner configuration database (magic {magic!r}, expected {MAGIC!r})"
        )
    if version != FORMAT_VERSION:
        raise DatabaseMismatch(
            f"database {path} has format version {version}; this version of hybrid-planner reads version "
            f"{FORMAT_VERSION}; rebuild it with `hybrid-planner db build`"
        )
    if _PREAMBLE.size + length > size:
        raise DatabaseError(
            f"database {path} is truncated: {size} bytes, its header alone needs {_PREAMBLE.size + length}"
        )
    text = mm[_PREAMBLE.size : _PREAMBLE.size + length].tobytes()
    if xxhash.xxh3_128_digest(text) != digest:
        raise DatabaseError(f"database {path} is corrupt: its header does not match its checksum")
    try:
        meta = json.loads(text)
        header = DatabaseHeader.from_dict(meta)
        data_bytes = int(meta["data_bytes"])
        if meta["checksum"]["algorithm"] != "xxh3_128":
            raise ValueError(f"unknown checksum algorithm {meta['checksum']['algorithm']!r}")
        missing = [name for name in ARRAY_NAMES if name not in meta["arrays"]]
        if missing:
            raise ValueError(f"no arrays {missing} (it has {sorted(meta['arrays'])})")
    except (ValueError, KeyError, TypeError) as exc:
        raise DatabaseError(f"database {path} has an unreadable header: {exc}") from exc
    data_offset = _align(_PREAMBLE.size + length, _DATA_ALIGN)
    expected = data_offset + data_bytes
    if size < expected:
        raise DatabaseError(f"database {path} is truncated: {size} bytes, its header describes {expected}")
    if size > expected:
        raise DatabaseError(
            f"database {path} is corrupt: {size - expected} unexpected bytes after its {expected} bytes"
        )
    return header, meta, data_offset


def open_file(path: Path) -> tuple[np.ndarray, DatabaseHeader, dict, int]:
    """Memory-map ``path`` and read its header: (map, header, raw header dict, data offset).

    Raises:
        DatabaseMismatch: another file format version.
        DatabaseError: the file is missing, truncated, foreign or has a corrupt header.
    """
    if not path.is_file():
        raise DatabaseError(f"no configuration database at {path}; build it with `hybrid-planner db build`")
    try:
        mm = np.memmap(path, dtype=np.uint8, mode="r")
    except (OSError, ValueError) as exc:  # an empty file cannot be mapped
        raise DatabaseError(f"database {path} cannot be mapped (truncated or unreadable): {exc}") from exc
    header, meta, data_offset = _read_header(path, mm)
    return mm, header, meta, data_offset


def verify_data(path: Path, mm: np.ndarray, meta: dict, data_offset: int) -> None:
    """Hash the data section and compare it with the header's digest.

    Raises:
        DatabaseError: the data does not match its checksum.
    """
    h = xxhash.xxh3_128()
    data = mm[data_offset:]
    for i in range(0, data.shape[0], _HASH_BLOCK):
        h.update(data[i : i + _HASH_BLOCK].data)
    if h.hexdigest() != meta["checksum"]["digest"]:
        raise DatabaseError(f"database {path} is corrupt: its data does not match its checksum (xxh3_128)")


def map_arrays(mm: np.ndarray, meta: dict, data_offset: int) -> dict[str, np.ndarray]:
    """Read-only views of the stored arrays (no copies)."""
    arrays = {}
    for name in ARRAY_NAMES:
        spec = meta["arrays"][name]
        dtype, shape = np.dtype(spec["dtype"]), tuple(spec["shape"])
        start = data_offset + int(spec["offset"])
        nbytes = dtype.itemsize * math.prod(shape)
        arrays[name] = mm[start : start + nbytes].view(type=np.ndarray).view(dtype).reshape(shape)
    return arrays
