"""The compiled interior-point kernel (ipm_kernel.c), built on first use and loaded by ctypes.

The C source ships with the package; the shared library is compiled once per source
version with the machine's C compiler ($CC, else cc, gcc or clang) into the user's cache
(~/.cache/springline, or $XDG_CACHE_HOME/springline; the temporary directory when that is
not writable) and reused by every process. Without a compiler, or with
SPRINGLINE_KERNEL=0, `load()` returns None and the engine runs the same method in numpy
(ipm.py), only slower.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("ipm_kernel.c")
_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_tried = False

_d = ctypes.POINTER(ctypes.c_double)
_l = ctypes.POINTER(ctypes.c_int64)
_u8 = ctypes.POINTER(ctypes.c_ubyte)
_L = ctypes.c_int64
_D = ctypes.c_double


def _cache_dirs() -> list[Path]:
    """Where the compiled library may live: the user's cache, else the temporary dir."""
    out = []
    try:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        out.append(Path(base) / "springline")
    except RuntimeError:  # no home directory
        pass
    out.append(Path(tempfile.gettempdir()) / f"springline-{os.getuid()}")
    return out


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def _build(target: Path) -> bool:
    """Compile SOURCE into `target` (atomically: several processes may race)."""
    cc = _compiler()
    if cc is None:
        return False
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
        os.close(fd)
    except OSError:  # not writable
        return False
    cmd = [cc, "-O3", "-shared", "-fPIC", "-o", tmp, str(SOURCE), "-lm"]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=120, check=False)
        if done.returncode != 0:
            return False
        os.replace(tmp, target)
        return True
    except (OSError, subprocess.SubprocessError):
        return False
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _declare(lib: ctypes.CDLL) -> None:
    lib.ipm_iterate.restype = _L
    lib.ipm_iterate.argtypes = [_L, _L, _L, _d, _d, _L, _l, _d, _d, _u8, _d, _d, _d, _D, _D, _D, _L]
    lib.kkt_residual.restype = _D
    lib.kkt_residual.argtypes = [_L, _L] + [ctypes.c_void_p] * 11 + [_D, ctypes.c_void_p]


def load() -> ctypes.CDLL | None:
    """The kernel library, compiled if needed; None when it cannot be had (or is disabled)."""
    global _lib, _tried
    if _tried:
        return _lib
    with _lock:
        if _tried:
            return _lib
        _tried = True
        if os.environ.get("SPRINGLINE_KERNEL", "1") == "0":
            return None
        try:
            digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]
        except OSError:
            return None
        tag = f"{sys.implementation.cache_tag}-{sysconfig.get_platform()}".replace("/", "_")
        name = f"ipm_kernel-{digest}-{tag}.so"
        for folder in _cache_dirs():
            target = folder / name
            if not target.exists() and not _build(target):
                continue
            try:
                lib = ctypes.CDLL(str(target))
                _declare(lib)
            except (OSError, AttributeError):
                continue
            _lib = lib
            break
        return _lib


def ptr(a: np.ndarray, kind=_d):
    """ctypes pointer to a contiguous array's data (the caller keeps the array alive)."""
    return a.ctypes.data_as(kind)


def iterate(
    lib: ctypes.CDLL,
    ab_P: np.ndarray,
    q: np.ndarray,
    node: np.ndarray,
    coef: np.ndarray,
    h: np.ndarray,
    fixed: np.ndarray,
    z: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    tol: float,
    scale_h: float,
    scale_q: float,
    max_iter: int,
    n_nodes: int,
    dim: int,
) -> int:
    """Run the interior-point iteration in place on z, s, w; its status (see the C file)."""
    k = ab_P.shape[0] - 1
    ab_P = np.ascontiguousarray(ab_P, dtype=np.float64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    node = np.ascontiguousarray(node, dtype=np.int64)
    coef = np.ascontiguousarray(coef, dtype=np.float64)
    h = np.ascontiguousarray(h, dtype=np.float64)
    fixed = np.ascontiguousarray(fixed, dtype=np.uint8)
    for a in (z, s, w):
        if not (a.flags.c_contiguous and a.dtype == np.float64):
            raise ValueError("z, s and w must be contiguous float64 arrays")
    args = (n_nodes, dim, k, ptr(ab_P), ptr(q), len(h), ptr(node, _l), ptr(coef), ptr(h))
    rest = (ptr(fixed, _u8), ptr(z), ptr(s), ptr(w), tol, scale_h, scale_q, max_iter)
    return int(lib.ipm_iterate(*args, *rest))


def _f64(a: np.ndarray) -> bool:
    return a.dtype == np.float64 and a.flags.c_contiguous


class KKTCheck:
    """kkt_residual for one QP's fixed P, q and A: their pointers taken once (the per-call
    cost is then the bounds and iterate only). None from `__call__`: not the kernel's form."""

    def __init__(self, lib: ctypes.CDLL, P, q, A) -> None:
        self.lib = lib
        self.ok = (
            A.format == "csr"
            and P.format == "csr"
            and all(a.dtype == np.int32 for a in (A.indices, A.indptr, P.indices, P.indptr))
            and all(_f64(a) for a in (A.data, P.data, q))
            and P.shape == (A.shape[1], A.shape[1])
            and len(q) == A.shape[1]
        )
        self.m, self.n = A.shape
        self._keep = (P, q, A)  # the arrays behind the pointers stay alive
        self.ptrs = (
            A.indptr.ctypes.data, A.indices.ctypes.data, A.data.ctypes.data,
            P.indptr.ctypes.data, P.indices.ctypes.data, P.data.ctypes.data, q.ctypes.data,
        ) if self.ok else ()  # fmt: skip
        self.work = np.empty(self.n)

    def __call__(self, l, u, v, y, inf: float) -> float | None:
        if not self.ok or not all(_f64(a) for a in (l, u, v, y)):
            return None
        m, n = self.m, self.n
        if len(l) != m or len(u) != m or len(y) != m or len(v) != n:
            return None
        return float(
            self.lib.kkt_residual(
                m, n, *self.ptrs, l.ctypes.data, u.ctypes.data, v.ctypes.data, y.ctypes.data,
                inf, self.work.ctypes.data,
            )
        )  # fmt: skip


def kkt_residual(lib: ctypes.CDLL, P, q, A, l, u, v, y, inf: float) -> float | None:
    """qp.kkt_residual in C, or None when the arrays are not in the kernel's form (CSR
    with 32-bit indices, contiguous float64 vectors): the caller then uses numpy."""
    return KKTCheck(lib, P, q, A)(l, u, v, y, inf)
