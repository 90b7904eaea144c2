"""Bulk decoding of the PNG bytes LeRobot stores in an image column.

OpenCV's decoder releases the GIL, so a thread pool decodes in parallel straight into one
preallocated array; measured faster than PIL and than LeRobot's per-frame path
(benchmarks/bench_datasets.py).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pyarrow as pa

cv2.setNumThreads(1)  # parallelism comes from our pool; OpenCV's own would oversubscribe


def png_bytes(column: pa.ChunkedArray | pa.Array) -> list[bytes | None]:
    """The ``bytes`` field of a LeRobot image column (struct<bytes, path>)."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    return column.field("bytes").to_pylist()


def decode_one(data: bytes | None) -> np.ndarray | None:
    """One PNG as RGB uint8 (H, W, 3), or None when it does not decode."""
    if not data:
        return None
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        return None
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def decode_all(blobs: list[bytes | None], shape: tuple[int, ...], threads: int | None = None):
    """Decode every PNG into one uint8 array [N, *shape]; returns (array, bad row indices)."""
    out = np.empty((len(blobs), *shape), dtype=np.uint8)
    bad: list[int] = []

    def decode_into(row: int) -> None:
        image = decode_one(blobs[row])
        if image is None or image.shape != tuple(shape):
            bad.append(row)
            out[row] = 0
        else:
            out[row] = image

    threads = threads or min(8, os.cpu_count() or 1)
    if threads == 1 or len(blobs) < 64:
        for row in range(len(blobs)):
            decode_into(row)
    else:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(decode_into, range(len(blobs)), chunksize=64))
    return out, sorted(bad)
