"""Compiled CPU renderer (csrc/raster2dgs.cpp): same maths as project.py + torch_backend.py, with a
hand-written backward end to end.

One autograd Function (``_Render``) runs projection (quaternion -> ray transform M, camera-facing
normals), exact screen bounds, tile binning (counting sort by centre depth), splat-major per-tile
compositing with early termination, and the image finishing (background, depth / alpha); its
backward walks each tile back to front (3DGS style) and chains dL/dM to means / quats / scales.
Only a handful of torch calls remain, which matters on a small shared CPU where every parallel
torch op pays a thread-barrier.

Built automatically on first use with the system C++ compiler (``$CXX`` or ``g++``, ``-O3
-march=native``, std::thread over tiles) into a per-user cache
(``$GEAR_CACHE_DIR`` or ``~/.cache/gear-twin``/render_cpp/<hash>/); later processes reuse it.
Plain C ABI called through ctypes with tensor data pointers, so no torch headers, ninja or ABI
matching are needed and a build takes a few seconds. ``GEAR_RENDER_NO_CPP=1`` disables it.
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

from gear.render.project import Projected, RasterSettings, TorchCamera, ray_transforms
from gear.render.surfels import Surfels

log = logging.getLogger(__name__)
_CSRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "csrc")
_SRC = [os.path.join(_CSRC, f) for f in ("raster2dgs.cpp", "geometry2dgs.cpp")]
_HEADERS = [os.path.join(_CSRC, "common.h")]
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
    src = b""
    for path in [*_SRC, *_HEADERS]:
        with open(path, "rb") as f:
            src += f.read()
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
        cmd = [cxx, *_FLAGS, *_SRC, "-o", tmp]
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
            if lib.gear_raster_abi_version() != 5:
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


def bin_tiles(M: torch.Tensor, opac: torch.Tensor, depth: torch.Tensor, cam: TorchCamera, s: RasterSettings):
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


def project(surfels: Surfels, cam: TorchCamera, settings: RasterSettings) -> Projected:
    """``project.project`` with the compiled binner: the same ray transforms (torch, differentiable) and
    the same tile bins, binned by ``bin_tiles``."""
    M, normals, depth = ray_transforms(surfels, cam)
    with torch.no_grad():
        pix, offsets, flat_ids, visible, tx, ty = bin_tiles(M.detach(), surfels.opacities.detach(), depth, cam,
                                                            settings)
    return Projected(M, normals, depth, visible, pix, offsets, flat_ids, tx, ty)


def _camera_blob(cam: TorchCamera, dtype: torch.dtype) -> torch.Tensor:
    """[24] K (9), w2c rows 0..2 (12), camera centre (3) as the kernel expects."""
    return torch.cat([cam.K.reshape(-1), cam.w2c[:3].reshape(-1), cam.center.reshape(-1)]).to(dtype).contiguous()


class _Render(torch.autograd.Function):
    """Whole CPU render (projection, binning, compositing, image finishing) in compiled code; the
    backward is hand-written end to end. Differentiable inputs: means, quats, scales, opacities,
    colors, features."""

    @staticmethod
    def forward(ctx, means, quats, scales, opac, colors, feats, cam, bg, s):
        lib, sfx = _load(), _suffix(means.dtype)
        dt = means.dtype
        means, quats, scales, opac, colors, feats = (t.detach().to(dt).contiguous()
                                                     for t in (means, quats, scales, opac, colors, feats))
        N, C, W, H = means.shape[0], feats.shape[1], cam.width, cam.height
        D = 6 + C
        blob, bg = _camera_blob(cam, dt), bg.to(dt).contiguous()
        M, depth = means.new_empty(N, 9), means.new_empty(N)
        flip = torch.empty(N, dtype=torch.int8)
        vals = means.new_empty(N, D)
        n64 = ctypes.c_int64(N)
        getattr(lib, f"gear_project_fwd_{sfx}")(n64, ctypes.c_int(C), _ptr(blob), _ptr(means), _ptr(quats),
                                                  _ptr(scales), _ptr(colors), _ptr(feats), _ptr(M), _ptr(depth),
                                                  _ptr(flip), _ptr(vals))
        bbox, offsets, flat_ids, visible, tx, ty = bin_tiles(M, opac, depth, cam, s)
        proj = _Bins(tx, ty)
        out_v, out_d, out_T, out_a = (means.new_empty(H, W, D), means.new_empty(H, W), means.new_empty(H, W),
                                      means.new_empty(H, W, 1))
        n_contrib = torch.empty(H, W, dtype=torch.int32)
        geo = (offsets, flat_ids, bbox)
        getattr(lib, f"gear_raster_fwd_{sfx}")(*_common_args(proj, N, D, W, H, s), *map(_ptr, geo), _ptr(M),
                                                 _ptr(opac), _ptr(vals), _ptr(out_v), _ptr(out_d), _ptr(out_T),
                                                 _ptr(out_a), _ptr(n_contrib))
        rgb, feat, nrm, dimg = (means.new_empty(H, W, 3), means.new_empty(H, W, C), means.new_empty(H, W, 3),
                                means.new_empty(H, W, 1))
        getattr(lib, f"gear_finish_fwd_{sfx}")(ctypes.c_int64(H * W), ctypes.c_int(C), _ptr(out_v), _ptr(out_d),
                                                 _ptr(out_T), _ptr(bg), _ptr(rgb), _ptr(feat), _ptr(nrm), _ptr(dimg))
        ctx.save_for_backward(means, quats, scales, opac, vals, M, flip, out_d, out_T, n_contrib, blob, bg, *geo)
        ctx.meta = (proj, W, H, C, s)
        ctx.mark_non_differentiable(visible)
        return rgb, out_a, dimg, nrm, feat, visible

    @staticmethod
    def backward(ctx, g_rgb, g_a, g_dimg, g_nrm, g_feat, _g_vis):
        means, quats, scales, opac, vals, M, flip, out_d, out_T, n_contrib, blob, bg, *geo = ctx.saved_tensors
        proj, W, H, C, s = ctx.meta
        lib, sfx, dt = _load(), _suffix(means.dtype), means.dtype
        N, D = vals.shape
        grads = []
        for g, shape in ((g_rgb, (H, W, 3)), (g_feat, (H, W, C)), (g_nrm, (H, W, 3)), (g_dimg, (H, W, 1)),
                         (g_a, (H, W, 1))):
            grads.append(torch.zeros(shape, dtype=dt) if g is None else g.to(dt).contiguous())
        g_vals, g_dsum, g_alpha = means.new_empty(H, W, D), means.new_empty(H, W), means.new_empty(H, W)
        getattr(lib, f"gear_finish_bwd_{sfx}")(ctypes.c_int64(H * W), ctypes.c_int(C), _ptr(out_d), _ptr(out_T),
                                                 _ptr(bg), *map(_ptr, grads), _ptr(g_vals), _ptr(g_dsum),
                                                 _ptr(g_alpha))
        nt = torch.get_num_threads()
        gM, gO, gV = means.new_empty(nt, N, 9), means.new_empty(nt, N), means.new_empty(nt, N, D)
        getattr(lib, f"gear_raster_bwd_{sfx}")(*_common_args(proj, N, D, W, H, s), *map(_ptr, geo), _ptr(M),
                                                 _ptr(opac), _ptr(vals), _ptr(out_T), _ptr(n_contrib),
                                                 _ptr(g_vals), _ptr(g_dsum), _ptr(g_alpha), _ptr(gM), _ptr(gO),
                                                 _ptr(gV))
        g_means, g_quats, g_scales = means.new_empty(N, 3), means.new_empty(N, 4), means.new_empty(N, 2)
        getattr(lib, f"gear_project_bwd_{sfx}")(ctypes.c_int64(N), ctypes.c_int(C), _ptr(blob), _ptr(means),
                                                  _ptr(quats), _ptr(scales), _ptr(flip), _ptr(gM), _ptr(gV),
                                                  _ptr(g_means), _ptr(g_quats), _ptr(g_scales))
        gV0 = gV[0]
        return g_means, g_quats, g_scales, gO[0], gV0[:, :3], gV0[:, 3:3 + C], None, None, None


class _Bins:
    """Tile grid of one render (what the raster kernel's argument packing needs)."""

    def __init__(self, tiles_x: int, tiles_y: int):
        self.tiles_x, self.tiles_y = tiles_x, tiles_y


def render(surfels: Surfels, cam: TorchCamera, features: torch.Tensor | None, background: torch.Tensor,
           s: RasterSettings):
    """Full compiled render. Returns rgb [H,W,3] (with background), alpha [H,W,1], depth [H,W,1]
    (normalized), normal [H,W,3], features [H,W,C] or None, visible [N]."""
    if _load() is None:
        raise RuntimeError(f"render backend 'cpp' unavailable: {_state.get('error')}")
    if surfels.device.type != "cpu":
        raise ValueError("render backend 'cpp' needs CPU tensors")
    dt = surfels.dtype
    _suffix(dt)
    feats = features if features is not None else surfels.means.new_zeros(len(surfels), 0)
    if torch.is_tensor(background) and background.requires_grad:
        raise ValueError("render backend 'cpp' does not differentiate the background; use backend='torch'")
    rgb, alpha, depth, nrm, feat, visible = _Render.apply(
        surfels.means, surfels.quats, surfels.scales, surfels.opacities, surfels.colors, feats, cam,
        background.detach(), s)
    return rgb, alpha, depth, nrm, (feat if features is not None else None), visible
