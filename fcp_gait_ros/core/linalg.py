"""Products of 3-vectors and 3x3 matrices that give the same bits on every x86-64 CPU.

numpy's ``@``, ``np.dot`` and ``np.linalg.norm`` on float64 arrays call OpenBLAS (even for
3x3), and OpenBLAS picks its kernels by the CPU it finds at run time (``DYNAMIC_ARCH``:
Prescott, Haswell, SkylakeX, Zen, ...).  The kernels sum in different orders and some
fuse multiply and add, so the last bit of a product depends on the machine; the walking
body is chaotic, and a last-bit difference grows into a different run within seconds.
Measured on one Intel Xeon, 5 s on flat ground, ``trajectory_sha256`` with the products
through numpy: ``2827e5f1`` with the kernels OpenBLAS chose (SkylakeX), ``bda781cf`` with
``OPENBLAS_CORETYPE=Haswell`` or ``Zen`` -- the hash an AMD EPYC gave --, ``275b715c``
with ``Prescott``.  With these functions the hash is the same under every core type
(test/test_determinism.py).

Each function works on Python floats, one IEEE operation at a time in a fixed order
(CPython never fuses a multiply and an add), and returns a new float64 array or a float.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["matvec", "matvec_t", "matmul", "dot", "norm"]


def matvec(m, v) -> np.ndarray:
    """``m @ v`` for a 3x3 matrix and a 3-vector."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(m, dtype=float).tolist()
    x, y, z = np.asarray(v, dtype=float).tolist()
    return np.array([a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z])


def matvec_t(m, v) -> np.ndarray:
    """``m.T @ v`` for a 3x3 matrix and a 3-vector."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(m, dtype=float).tolist()
    x, y, z = np.asarray(v, dtype=float).tolist()
    return np.array([a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z])


def matmul(m, n) -> np.ndarray:
    """``m @ n`` for two 3x3 matrices."""
    a = np.asarray(m, dtype=float).tolist()
    b = np.asarray(n, dtype=float).tolist()
    return np.array([[a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c] for c in range(3)]
                     for r in range(3)])


def dot(u, v) -> float:
    """``u @ v`` for two vectors of the same length, summed left to right."""
    total = 0.0
    for x, y in zip(np.asarray(u, dtype=float).tolist(), np.asarray(v, dtype=float).tolist()):
        total += x * y
    return total


def norm(u) -> float:
    """Euclidean length of a vector (``np.linalg.norm``)."""
    return math.sqrt(dot(u, u))
