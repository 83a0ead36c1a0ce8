"""How the public functions run a compiled loop of ``pushenv._kernels`` over numpy arrays.

A loop takes its inputs as the rows of one C-contiguous float64 array, so each public function
broadcasts its arguments, copies them in (``LOOP_CHUNK`` elements at a time for large arrays)
and reshapes the outputs to the broadcast shape.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

LOOP_CHUNK = 1 << 15  # elements per loop call on large arrays: bounds the input copy [elements]
_NDARRAY = np.ndarray  # a module global: faster to look up than np.ndarray in this hot loop


def any_array(*values: Any) -> bool:
    """True if any value is a numpy array: the call takes the array path."""
    for v in values:
        if isinstance(v, _NDARRAY):
            return True
    return False


def broadcast_shape(*values: Any) -> tuple[tuple[int, ...], int]:
    """(broadcast shape, its number of elements) of scalars and arrays."""
    shapes = {v.shape if isinstance(v, np.ndarray) else np.shape(v) for v in values}
    shapes.discard(())
    if len(shapes) <= 1:  # the usual case, without np.broadcast_shapes' cost (tens of us)
        shape = shapes.pop() if shapes else ()
    else:
        shape = np.broadcast_shapes(*shapes)
    return shape, math.prod(shape)


def run_loop(loop: Any, values: tuple[Any, ...], shape: tuple[int, ...], extra: tuple[Any, ...], *outs: Any) -> None:
    """Call a compiled loop on ``values`` broadcast to ``shape``; it fills ``outs`` (rows, size).

    The values are copied as float64 rows of one input array, ``LOOP_CHUNK`` elements at a time
    for large arrays (scalars and broadcast dimensions need no copy of their own).
    """
    m, size = len(values), math.prod(shape)
    if size <= LOOP_CHUNK:
        inp = np.empty((m, *shape))
        for j, v in enumerate(values):
            inp[j] = v
        loop(inp.reshape(m, size), 0, size, *extra, *outs)
        return
    flat = [np.broadcast_to(np.asarray(v, dtype=np.float64), shape).reshape(-1) for v in values]
    inp = np.empty((m, LOOP_CHUNK))
    for start in range(0, size, LOOP_CHUNK):
        count = min(LOOP_CHUNK, size - start)
        for row, f in zip(inp, flat):
            row[:count] = f[start : start + count]
        loop(inp, start, count, *extra, *outs)


def on_arrays(loop: Any, values: tuple[Any, ...], n_out: int, dtype: Any, extra: tuple[Any, ...]) -> tuple[Any, ...]:
    """The outputs of a compiled loop over ``values``, each in their broadcast shape."""
    shape, size = broadcast_shape(*values)
    out = np.empty((n_out, size), dtype=dtype)
    run_loop(loop, values, shape, extra, out)
    return tuple(row.reshape(shape) for row in out)
