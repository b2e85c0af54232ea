"""Compiled CPU rasterizer (csrc/raster2dgs.cpp): same maths as torch_backend, hand-written backward.

Built automatically on first use with the system C++ compiler (``$CXX`` or ``g++``, ``-O3
-march=native``, std::thread over tiles) into a per-user cache
(``$GEAR_CACHE_DIR`` or ``~/.cache/gear-twin``/render_cpp/<hash>/); later processes reuse it.
Plain C ABI called through ctypes with tensor data pointers, so no torch headers, ninja or ABI
matching are needed and a build takes a few seconds. ``GEAR_RENDER_NO_CPP=1`` disables it.
Projection and binning stay in torch (project.py), so autograd carries the kernel's gradients
wrt the ray transforms M, opacities and values back to means / quats / scales / features.
"""
from __future__ import annotations

import ctypes
import fcntl
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading

import torch

from gear.render.project import Projected, RasterSettings

log = logging.getLogger(__name__)
_SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "csrc", "raster2dgs.cpp")
_FLAGS = ["-O3", "-march=native", "-fno-math-errno", "-std=c++17", "-shared", "-fPIC", "-pthread"]
_lock = threading.Lock()
_state: dict = {}


def _cache_dir() -> str:
    root = os.environ.get("GEAR_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "gear-twin")
    return os.path.join(root, "render_cpp")


def _cpu_id() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next((ln for ln in f if ln.startswith("flags")), platform.processor())
    except OSError:
        return platform.processor()


def _build(cxx: str) -> str:
    """Compile (once per source/flags/CPU) and return the shared-library path."""
    with open(_SRC, "rb") as f:
        src = f.read()
    key = hashlib.sha1(src + " ".join([cxx] + _FLAGS).encode() + _cpu_id().encode()).hexdigest()[:16]
    out_dir = os.path.join(_cache_dir(), key)
    lib = os.path.join(out_dir, "raster2dgs.so")
    if os.path.isfile(lib):
        return lib
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, ".lock"), "w") as lk:
        fcntl.flock(lk, fcntl.LOCK_EX)  # concurrent first uses: one builds, the others wait
        if os.path.isfile(lib):
            return lib
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
        os.close(fd)
        cmd = [cxx, *_FLAGS, _SRC, "-o", tmp]
        log.info("building the C++ render kernel: %s", " ".join(cmd))
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            os.unlink(tmp)
            raise RuntimeError(f"`{' '.join(cmd)}` failed ({res.returncode}):\n{res.stderr[-2000:]}")
        os.replace(tmp, lib)
    return lib


def _load():
    with _lock:
        if "lib" in _state or "error" in _state:
            return _state.get("lib")
        try:
            if os.environ.get("GEAR_RENDER_NO_CPP"):
                raise RuntimeError("disabled by GEAR_RENDER_NO_CPP")
            cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
            if not cxx:
                raise RuntimeError("no C++ compiler found (install g++ or set $CXX)")
            lib = ctypes.CDLL(_build(cxx))
            if lib.gear_raster_abi_version() != 4:
                raise RuntimeError("stale C++ render kernel in the cache (ABI mismatch)")
            for name in ("gear_bound_f32", "gear_bound_f64"):
                getattr(lib, name).restype = ctypes.c_int64
            _state["lib"] = lib
        except Exception as e:  # noqa: BLE001 - reported through available()
            _state["error"] = f"{type(e).__name__}: {e}"
            log.warning("C++ render kernel unavailable: %s", _state["error"])
        return _state.get("lib")


def available() -> tuple[bool, str]:
    """(usable, reason); builds the kernel on the first call."""
    lib = _load()
    return (lib is not None), _state.get("error", "")


def _ptr(t: torch.Tensor):
    return ctypes.c_void_p(t.data_ptr())


def _common_args(proj: Projected, N: int, D: int, W: int, H: int, s: RasterSettings):
    ints = [N, D, W, H, s.tile_size, proj.tiles_x, proj.tiles_y, torch.get_num_threads()]
    dbls = [s.near, s.alpha_min, s.alpha_max, s.transmittance_min, s.lowpass_inv_sq]
    return [ctypes.c_int(v) for v in ints] + [ctypes.c_double(v) for v in dbls]


def _suffix(dtype: torch.dtype) -> str:
    if dtype == torch.float32:
        return "f32"
    if dtype == torch.float64:
        return "f64"
    raise TypeError(f"cpp render backend supports float32/float64, got {dtype}")


def bin_tiles(M: torch.Tensor, opac: torch.Tensor, depth: torch.Tensor, cam, s: RasterSettings):
    """Compiled twin of project._pixel_ranges + project._bin_tiles (no grad).

    Returns pix_bbox [N, 4] int32, tile_offsets [T + 1] int64, flat_ids [I] int64, visible [N] bool,
    tiles_x, tiles_y."""
    lib = _load()
    if lib is None:
        raise RuntimeError(f"render backend 'cpp' unavailable: {_state.get('error')}")
    M, opac = M.contiguous(), opac.to(M.dtype).contiguous()
    N, ts = M.shape[0], s.tile_size
    tx, ty = -(-cam.width // ts), -(-cam.height // ts)
    bbox = torch.empty(N, 4, dtype=torch.int32)
    offsets = torch.zeros(tx * ty + 1, dtype=torch.int64)
    dims = [ctypes.c_int(v) for v in (N, cam.width, cam.height, ts, tx, ty)]
    total = getattr(lib, f"gear_bound_{_suffix(M.dtype)}")(
        *dims, ctypes.c_double(s.near), ctypes.c_double(s.alpha_min), ctypes.c_double(s.lowpass_inv_sq),
        _ptr(M), _ptr(opac), _ptr(bbox), _ptr(offsets))
    order = torch.argsort(depth, stable=True).contiguous()
    flat_ids = torch.empty(int(total), dtype=torch.int64)
    lib.gear_fill_tiles(*dims, _ptr(order), _ptr(bbox), _ptr(offsets), _ptr(flat_ids))
    return bbox, offsets, flat_ids, bbox[:, 0] <= bbox[:, 1], tx, ty


class _Raster(torch.autograd.Function):
    @staticmethod
    def forward(ctx, M, opac, vals, proj, W, H, s):
        lib = _load()
        M, opac, vals = M.contiguous(), opac.contiguous(), vals.contiguous()
        N, D = vals.shape
        out_v = vals.new_empty(H, W, D)
        out_d = vals.new_empty(H, W)
        out_T = vals.new_empty(H, W)
        out_a = vals.new_empty(H, W)
        n_contrib = torch.empty(H, W, dtype=torch.int32)
        geo = (proj.tile_offsets.contiguous(), proj.flat_ids.contiguous(), proj.pix_bbox.contiguous())
        fn = getattr(lib, f"gear_raster_fwd_{_suffix(vals.dtype)}")
        fn(*_common_args(proj, N, D, W, H, s), *map(_ptr, geo), _ptr(M), _ptr(opac), _ptr(vals),
           _ptr(out_v), _ptr(out_d), _ptr(out_T), _ptr(out_a), _ptr(n_contrib))
        ctx.save_for_backward(M, opac, vals, out_T, n_contrib, *geo)
        ctx.meta = (proj, W, H, s)
        return out_v, out_d, out_a

    @staticmethod
    def backward(ctx, g_v, g_d, g_a):
        M, opac, vals, out_T, n_contrib, *geo = ctx.saved_tensors
        proj, W, H, s = ctx.meta
        N, D = vals.shape
        nt = torch.get_num_threads()
        zeros = lambda t, *shape: torch.zeros(*shape, dtype=vals.dtype) if t is None else t.contiguous()  # noqa: E731
        g_v, g_d, g_a = zeros(g_v, H, W, D), zeros(g_d, H, W), zeros(g_a, H, W)
        gM = vals.new_empty(nt, N, 9)  # per-thread buffers, zeroed and reduced into [0] by the kernel
        gO = vals.new_empty(nt, N)
        gV = vals.new_empty(nt, N, D)
        fn = getattr(_load(), f"gear_raster_bwd_{_suffix(vals.dtype)}")
        fn(*_common_args(proj, N, D, W, H, s), *map(_ptr, geo), _ptr(M), _ptr(opac), _ptr(vals),
           _ptr(out_T), _ptr(n_contrib), _ptr(g_v), _ptr(g_d), _ptr(g_a), _ptr(gM), _ptr(gO), _ptr(gV))
        return gM[0].reshape(N, 3, 3), gO[0], gV[0], None, None, None, None


def rasterize(proj: Projected, opac: torch.Tensor, vals: torch.Tensor, width: int, height: int,
              s: RasterSettings):
    """Same contract as torch_backend.rasterize: values [H, W, D], depth_sum [H, W], alpha [H, W]."""
    if _load() is None:
        raise RuntimeError(f"render backend 'cpp' unavailable: {_state.get('error')}")
    if vals.device.type != "cpu":
        raise ValueError("render backend 'cpp' needs CPU tensors")
    dt = vals.dtype
    return _Raster.apply(proj.M.to(dt), opac.to(dt), vals, proj, width, height, s)
