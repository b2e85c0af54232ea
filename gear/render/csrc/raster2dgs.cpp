// 2DGS surfel rasterizer for CPU: per-tile compositing and its hand-written backward.
//
// Mirrors gear/render/torch_backend.py (the parity oracle): each tile's splats, sorted by centre
// depth, are composited front to back (splat-major: each splat visits only its own pixels, the
// per-pixel state lives in tile-local arrays, so every pixel sees the same order as a pixel-major
// loop); ray-splat intersection by homogeneous plane intersection
// (u, v, 1) ~ (x M2 - M0) x (y M2 - M1); alpha = min(alpha_max, o * exp(-rho / 2)),
// rho = min(u^2 + v^2, lowpass * |x - c|^2); skip alpha < alpha_min; stop before T < t_min.
// Backward walks the same lists back to front (3DGS style), recovering T by division.
// Plain C ABI (called through ctypes with tensor data pointers); std::thread over tiles.
#include "common.h"

namespace {
using namespace gear2dgs;

template <typename T>
struct Splat {
  T A[3], B[3], C[3], m[9], cx, cy, o, rho_cut;
};


template <typename T>
inline void prepare(const T* m, T o, T amin, Splat<T>& s) {
  for (int c = 0; c < 9; ++c) s.m[c] = m[c];
  cross3(m + 3, m + 6, s.A);
  cross3(m + 6, m, s.B);
  cross3(m, m + 3, s.C);
  s.cx = m[2] / m[8];
  s.cy = m[5] / m[8];
  s.o = o;
  // alpha >= amin needs rho <= 2 ln(o / amin); small slack, the exact test follows the exp
  s.rho_cut = T(2) * std::log(std::max(o / amin, T(1))) * T(1.0001) + T(1e-4);
}

template <typename T>
struct Eval {
  T p[3], inv, u, v, rho3d, rho, shrink, zs, z, dx, dy, G, araw, a;
  bool bad, uclamp, vclamp, use3d;
};

// Fills e and returns whether the splat contributes to pixel (x, y) (alpha >= amin, z > near).
template <typename T>
inline bool evaluate(const Splat<T>& s, T x, T y, T lowpass, T r2max, T amin, T amax, T near, Eval<T>& e) {
  for (int c = 0; c < 3; ++c) e.p[c] = x * s.A[c] + y * s.B[c] + s.C[c];
  e.dx = x - s.cx;
  e.dy = y - s.cy;
  const T rho2d = lowpass * (e.dx * e.dx + e.dy * e.dy);
  const T lim = T(1e3);
  e.bad = std::fabs(e.p[2]) < T(1e-20);
  // cheap rejection (no division): both rho3d = |p01|^2 / p2^2 and rho2d beyond the cut
  if (rho2d > s.rho_cut && (e.bad || e.p[0] * e.p[0] + e.p[1] * e.p[1] > s.rho_cut * e.p[2] * e.p[2])) return false;
  if (e.bad) {
    e.u = e.v = lim;
    e.uclamp = e.vclamp = true;
    e.inv = 0;
  } else {
    e.inv = T(1) / e.p[2];
    const T u = e.p[0] * e.inv, v = e.p[1] * e.inv;
    e.uclamp = (u < -lim) || (u > lim);
    e.vclamp = (v < -lim) || (v > lim);
    e.u = std::min(std::max(u, -lim), lim);
    e.v = std::min(std::max(v, -lim), lim);
  }
  e.rho3d = e.u * e.u + e.v * e.v;
  e.use3d = e.rho3d <= rho2d;
  e.rho = e.use3d ? e.rho3d : rho2d;
  if (e.rho > s.rho_cut) return false;
  e.G = std::exp(T(-0.5) * e.rho);
  e.araw = s.o * e.G;
  e.a = std::min(amax, e.araw);
  if (!(e.a >= amin)) return false;
  e.shrink = e.rho3d > r2max ? std::sqrt(r2max / e.rho3d) : T(1);
  e.zs = e.u * s.m[6] + e.v * s.m[7];
  e.z = e.shrink * e.zs + s.m[8];
  return e.z > near;
}

template <typename F>
void parallel_tiles(const Params& P, F&& fn) {
  // Static strided assignment (thread k takes tiles k, k + nt, ...): each thread's gradient buffer then
  // sums in a fixed order, so results are bitwise repeatable for a given thread count.
  const int T = P.tiles_x * P.tiles_y;
  const int nt = std::max(1, std::min(P.nthreads, T));
  auto worker = [&](int tid) {
    for (int t = tid; t < T; t += nt) fn(t, tid);
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < nt; ++i) pool.emplace_back(worker, i);
  worker(0);
  for (auto& th : pool) th.join();
}

// Pixel rectangle of splat i inside tile (tx, ty); false when empty.
struct Rect {
  int x0, x1, y0, y1;
};
inline bool clip(const int32_t* bb, int px0, int py0, int tw, int th, Rect& r) {
  r.x0 = std::max(bb[0], px0);
  r.x1 = std::min(bb[1], px0 + tw - 1);
  r.y0 = std::max(bb[2], py0);
  r.y1 = std::min(bb[3], py0 + th - 1);
  return r.x0 <= r.x1 && r.y0 <= r.y1;
}

// Splat-major within a tile: splats in depth order, each visiting only its own pixels, with the
// per-pixel compositing state in tile-local arrays (same per-pixel order as a pixel-major loop).
template <typename T>
void forward(const Params& P, const int64_t* offsets, const int64_t* ids, const int32_t* bbox, const T* M,
             const T* opac, const T* vals, T* out_vals, T* out_depth, T* out_T, T* out_alpha, int32_t* n_contrib) {
  const T r2max = T(-2.0 * std::log(P.alpha_min));
  const T lp = T(P.lowpass), amin = T(P.alpha_min), amax = T(P.alpha_max), tmin = T(P.t_min);
  const T near = T(P.near);
  const int D = P.D, ts = P.ts;
  parallel_tiles(P, [&](int t, int) {
    const int px0 = (t % P.tiles_x) * ts, py0 = (t / P.tiles_x) * ts;
    const int tw = std::min(ts, P.W - px0), th = std::min(ts, P.H - py0);
    const int64_t s0 = offsets[t], cnt = offsets[t + 1] - offsets[t];
    std::vector<T> Tr(ts * ts, T(1)), acc((size_t)ts * ts * D, T(0)), dsum(ts * ts, T(0));
    std::vector<int32_t> last(ts * ts, 0);
    std::vector<char> alive(ts * ts, 1);
    int n_alive = tw * th;
    for (int64_t j = 0; j < cnt && n_alive > 0; ++j) {
      const int64_t i = ids[s0 + j];
      Rect r;
      if (!clip(bbox + 4 * i, px0, py0, tw, th, r)) continue;
      Splat<T> sp;
      prepare(M + 9 * i, opac[i], amin, sp);
      const T* vi = vals + (int64_t)D * i;
      for (int py = r.y0; py <= r.y1; ++py) {
        for (int px = r.x0; px <= r.x1; ++px) {
          const int q = (py - py0) * ts + (px - px0);
          if (!alive[q]) continue;
          Eval<T> e;
          if (!evaluate(sp, T(px) + T(0.5), T(py) + T(0.5), lp, r2max, amin, amax, near, e)) continue;
          const T a = e.a;
          const T test_T = Tr[q] * (T(1) - a);
          if (test_T < tmin) {
            alive[q] = 0;
            --n_alive;
            continue;
          }
          const T w = a * Tr[q];
          T* aq = acc.data() + (size_t)q * D;
          for (int d = 0; d < D; ++d) aq[d] += w * vi[d];
          dsum[q] += w * e.z;
          Tr[q] = test_T;
          last[q] = int32_t(j + 1);
        }
      }
    }
    for (int ly = 0; ly < th; ++ly) {
      for (int lx = 0; lx < tw; ++lx) {
        const int q = ly * ts + lx;
        const int64_t pix = (int64_t)(py0 + ly) * P.W + (px0 + lx);
        for (int d = 0; d < D; ++d) out_vals[pix * D + d] = acc[(size_t)q * D + d];
        out_depth[pix] = dsum[q];
        out_T[pix] = Tr[q];
        out_alpha[pix] = T(1) - Tr[q];
        n_contrib[pix] = last[q];
      }
    }
  });
}

// Per-splat gradient accumulators in the linear parametrization; converted to dL/dM once per tile.
template <typename T>
struct SplatGrad {
  T gA[3], gB[3], gC[3], gm[9], g_cx, g_cy;
};

// Accumulate one pixel-splat pair given dL/d(rho) and dL/d(z).
template <typename T>
inline void grad_pair(const Splat<T>& s, const Eval<T>& e, T x, T y, T lp, T r2max, T g_rho, T g_z, SplatGrad<T>& g) {
  T g_rho3d = e.use3d ? g_rho : T(0);
  const T g_rho2d = e.use3d ? T(0) : g_rho;
  // z = shrink * (u m6 + v m7) + m8
  g.gm[6] += g_z * e.shrink * e.u;
  g.gm[7] += g_z * e.shrink * e.v;
  g.gm[8] += g_z;
  T g_u = g_z * e.shrink * s.m[6], g_v = g_z * e.shrink * s.m[7];
  if (e.rho3d > r2max) g_rho3d += g_z * e.zs * (T(-0.5) * e.shrink / e.rho3d);
  g_u += g_rho3d * T(2) * e.u;
  g_v += g_rho3d * T(2) * e.v;
  if (e.uclamp) g_u = 0;
  if (e.vclamp) g_v = 0;
  if (!e.bad) {
    const T gp[3] = {g_u * e.inv, g_v * e.inv, -(g_u * e.u + g_v * e.v) * e.inv};
    for (int c = 0; c < 3; ++c) {
      g.gA[c] += x * gp[c];
      g.gB[c] += y * gp[c];
      g.gC[c] += gp[c];
    }
  }
  g.g_cx += -T(2) * lp * e.dx * g_rho2d;
  g.g_cy += -T(2) * lp * e.dy * g_rho2d;
}

// dL/dM from the accumulators: A = M1 x M2, B = M2 x M0, C = M0 x M1, c = (M02, M12) / M22.
template <typename T>
inline void finish_grad(const Splat<T>& s, SplatGrad<T>& g, T* out) {
  const T* m = s.m;
  T t[3];
  cross3(m + 6, g.gA, t);  // dM1 += M2 x gA
  for (int c = 0; c < 3; ++c) g.gm[3 + c] += t[c];
  cross3(g.gA, m + 3, t);  // dM2 += gA x M1
  for (int c = 0; c < 3; ++c) g.gm[6 + c] += t[c];
  cross3(m, g.gB, t);  // dM2 += M0 x gB
  for (int c = 0; c < 3; ++c) g.gm[6 + c] += t[c];
  cross3(g.gB, m + 6, t);  // dM0 += gB x M2
  for (int c = 0; c < 3; ++c) g.gm[c] += t[c];
  cross3(m + 3, g.gC, t);  // dM0 += M1 x gC
  for (int c = 0; c < 3; ++c) g.gm[c] += t[c];
  cross3(g.gC, m, t);  // dM1 += gC x M0
  for (int c = 0; c < 3; ++c) g.gm[3 + c] += t[c];
  g.gm[2] += g.g_cx / m[8];
  g.gm[5] += g.g_cy / m[8];
  g.gm[8] -= (g.g_cx * s.cx + g.g_cy * s.cy) / m[8];
  for (int c = 0; c < 9; ++c) out[c] += g.gm[c];
}

template <typename T>
void backward(const Params& P, const int64_t* offsets, const int64_t* ids, const int32_t* bbox, const T* M,
              const T* opac, const T* vals, const T* out_T, const int32_t* n_contrib, const T* g_vals,
              const T* g_depth, const T* g_alpha, T* gM, T* g_opac, T* gV) {
  const T r2max = T(-2.0 * std::log(P.alpha_min));
  const T lp = T(P.lowpass), amin = T(P.alpha_min), amax = T(P.alpha_max);
  const T near = T(P.near);
  const int D = P.D, ts = P.ts;
  const int64_t N = P.N;
  const int nt = std::max(1, std::min(P.nthreads, P.tiles_x * P.tiles_y));
  std::fill(gM, gM + (int64_t)nt * N * 9, T(0));
  std::fill(g_opac, g_opac + (int64_t)nt * N, T(0));
  std::fill(gV, gV + (int64_t)nt * N * D, T(0));
  parallel_tiles(P, [&](int t, int tid) {
    T* gm_t = gM + (int64_t)tid * N * 9;
    T* go_t = g_opac + (int64_t)tid * N;
    T* gv_t = gV + (int64_t)tid * N * D;
    const int px0 = (t % P.tiles_x) * ts, py0 = (t / P.tiles_x) * ts;
    const int tw = std::min(ts, P.W - px0), th = std::min(ts, P.H - py0);
    const int64_t s0 = offsets[t];
    const int n = ts * ts;
    std::vector<T> Tr(n), Tf(n), S((size_t)n * D, T(0)), Sz(n, T(0)), gC((size_t)n * D), gD(n), gA(n);
    std::vector<int32_t> nc(n, 0);
    int32_t jmax = 0;
    for (int ly = 0; ly < th; ++ly) {
      for (int lx = 0; lx < tw; ++lx) {
        const int q = ly * ts + lx;
        const int64_t pix = (int64_t)(py0 + ly) * P.W + (px0 + lx);
        Tr[q] = Tf[q] = out_T[pix];
        nc[q] = n_contrib[pix];
        jmax = std::max(jmax, nc[q]);
        gD[q] = g_depth[pix];
        gA[q] = g_alpha[pix];
        for (int d = 0; d < D; ++d) gC[(size_t)q * D + d] = g_vals[pix * D + d];
      }
    }
    std::vector<T> gv(D);
    for (int64_t j = jmax - 1; j >= 0; --j) {
      const int64_t i = ids[s0 + j];
      Rect r;
      if (!clip(bbox + 4 * i, px0, py0, tw, th, r)) continue;
      Splat<T> sp;
      prepare(M + 9 * i, opac[i], amin, sp);
      const T* vi = vals + (int64_t)D * i;
      SplatGrad<T> sg = {};
      T go = 0;
      std::fill(gv.begin(), gv.end(), T(0));
      bool touched = false;
      for (int py = r.y0; py <= r.y1; ++py) {
        for (int px = r.x0; px <= r.x1; ++px) {
          const int q = (py - py0) * ts + (px - px0);
          if (j >= nc[q]) continue;
          const T x = T(px) + T(0.5), y = T(py) + T(0.5);
          Eval<T> e;
          if (!evaluate(sp, x, y, lp, r2max, amin, amax, near, e)) continue;
          touched = true;
          const T a = e.a, iom = T(1) / (T(1) - a);
          Tr[q] = Tr[q] * iom;  // transmittance in front of splat i
          const T w = a * Tr[q];
          T* Sq = S.data() + (size_t)q * D;
          const T* gq = gC.data() + (size_t)q * D;
          T g_a = gA[q] * Tf[q] * iom + gD[q] * (Tr[q] * e.z - Sz[q] * iom);
          for (int d = 0; d < D; ++d) {
            gv[d] += w * gq[d];
            g_a += gq[d] * (Tr[q] * vi[d] - Sq[d] * iom);
            Sq[d] += w * vi[d];
          }
          Sz[q] += w * e.z;
          T g_rho = 0;
          if (e.araw < amax) {
            go += g_a * e.G;
            g_rho = g_a * sp.o * e.G * T(-0.5);
          }
          grad_pair(sp, e, x, y, lp, r2max, g_rho, w * gD[q], sg);
        }
      }
      if (!touched) continue;
      finish_grad(sp, sg, gm_t + 9 * i);
      go_t[i] += go;
      for (int d = 0; d < D; ++d) gv_t[(int64_t)D * i + d] += gv[d];
    }
  });
  for (int k = 1; k < nt; ++k) {  // reduce the per-thread buffers into the first
    for (int64_t c = 0; c < N * 9; ++c) gM[c] += gM[k * N * 9 + c];
    for (int64_t c = 0; c < N; ++c) g_opac[c] += g_opac[k * N + c];
    for (int64_t c = 0; c < N * D; ++c) gV[c] += gV[k * N * D + c];
  }
}

}  // namespace

#define GEAR_FWD(NAME, T)                                                                                      \
  extern "C" void NAME(int N, int D, int W, int H, int ts, int tiles_x, int tiles_y, int nthreads, double near, \
                       double amin, double amax, double tmin, double lp, const int64_t* offsets,               \
                       const int64_t* ids, const int32_t* bbox, const T* M, const T* opac, const T* vals,      \
                       T* out_vals, T* out_depth, T* out_T, T* out_alpha, int32_t* n_contrib) {              \
    forward<T>(make_params(N, D, W, H, ts, tiles_x, tiles_y, nthreads, near, amin, amax, tmin, lp), offsets,   \
               ids, bbox, M, opac, vals, out_vals, out_depth, out_T, out_alpha, n_contrib);                               \
  }
#define GEAR_BWD(NAME, T)                                                                                      \
  extern "C" void NAME(int N, int D, int W, int H, int ts, int tiles_x, int tiles_y, int nthreads, double near, \
                       double amin, double amax, double tmin, double lp, const int64_t* offsets,               \
                       const int64_t* ids, const int32_t* bbox, const T* M, const T* opac, const T* vals,      \
                       const T* out_T, const int32_t* n_contrib, const T* g_vals, const T* g_depth,            \
                       const T* g_alpha, T* gM, T* g_opac, T* gV) {                                            \
    backward<T>(make_params(N, D, W, H, ts, tiles_x, tiles_y, nthreads, near, amin, amax, tmin, lp), offsets,  \
                ids, bbox, M, opac, vals, out_T, n_contrib, g_vals, g_depth, g_alpha, gM, g_opac, gV);         \
  }

GEAR_FWD(gear_raster_fwd_f32, float)
GEAR_FWD(gear_raster_fwd_f64, double)
GEAR_BWD(gear_raster_bwd_f32, float)
GEAR_BWD(gear_raster_bwd_f64, double)

extern "C" int gear_raster_abi_version() { return 5; }
