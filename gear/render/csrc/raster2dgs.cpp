// 2DGS surfel rasterizer for CPU: forward compositing and hand-written backward.
//
// Mirrors gear/render/torch_backend.py exactly (the parity oracle): per tile, per pixel, walk the
// tile's depth-sorted splat list front to back; ray-splat intersection by homogeneous plane
// intersection (u, v, 1) ~ (x M2 - M0) x (y M2 - M1); alpha = min(alpha_max, o * exp(-rho / 2)),
// rho = min(u^2 + v^2, lowpass * |x - c|^2); skip alpha < alpha_min; stop before T < t_min.
// Backward walks the same list back to front (3DGS style), recovering T by division.
// Plain C ABI (called through ctypes with tensor data pointers); threads over tiles.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

namespace {

struct Params {
  int N, D, W, H, ts, tiles_x, tiles_y, nthreads;
  double near, alpha_min, alpha_max, t_min, lowpass;
};

// Per-splat constants. p = (x M2 - M0) x (y M2 - M1) is linear in the pixel:
// p = x A + y B + C with A = M1 x M2, B = M2 x M0, C = M0 x M1 (M2 x M2 = 0).
template <typename T>
struct Splat {
  T A[3], B[3], C[3], m[9], cx, cy, o, rho_cut;
};

template <typename T>
inline void cross3(const T* a, const T* b, T* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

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
  const int T = P.tiles_x * P.tiles_y;
  std::atomic<int> next(0);
  auto worker = [&](int tid) {
    for (int t = next.fetch_add(1); t < T; t = next.fetch_add(1)) fn(t, tid);
  };
  const int nt = std::max(1, std::min(P.nthreads, T));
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
          const T a = e.a, om = T(1) - a;
          Tr[q] = Tr[q] / om;  // transmittance in front of splat i
          const T w = a * Tr[q];
          T* Sq = S.data() + (size_t)q * D;
          const T* gq = gC.data() + (size_t)q * D;
          T g_a = gA[q] * Tf[q] / om + gD[q] * (Tr[q] * e.z - Sz[q] / om);
          for (int d = 0; d < D; ++d) {
            gv[d] += w * gq[d];
            g_a += gq[d] * (Tr[q] * vi[d] - Sq[d] / om);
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

// Exact screen bound of each splat (mirrors project._pixel_ranges): the alpha_min disk's bounding
// square projected through its corners, united with the low-pass circle; whole image when the
// disk crosses the near plane. Writes bbox [N, 4] (x0, x1, y0, y1; x0 > x1 = culled) and counts
// splats per tile into offsets[1 .. T]; returns the number of (tile, splat) pairs.
template <typename T>
int64_t bound(const Params& P, const T* M, const T* opac, int32_t* bbox, int64_t* offsets) {
  const int W = P.W, H = P.H, ts = P.ts;
  const double big_lim = double(std::max(W, H) + ts);
  int64_t total = 0;
  for (int64_t i = 0; i < P.N; ++i) {
    const T* m = M + 9 * i;
    const double zc = m[8], o = opac[i];
    bool ok = zc > P.near && o >= P.alpha_min;
    for (int c = 0; c < 9; ++c) ok = ok && std::isfinite(double(m[c]));
    int32_t* bb = bbox + 4 * i;
    bb[0] = ts;
    bb[1] = 0;
    bb[2] = ts;
    bb[3] = 0;
    if (!ok) continue;
    const double L = std::log(std::max(o / P.alpha_min, 1.0));
    const double r3 = std::sqrt(2.0 * L), r2 = std::sqrt(2.0 * L / P.lowpass);
    double lo[2], hi[2];
    const double cx = m[2] / std::max(zc, P.near), cy = m[5] / std::max(zc, P.near);
    lo[0] = cx - r2, hi[0] = cx + r2, lo[1] = cy - r2, hi[1] = cy + r2;
    bool behind = false;
    for (int k = 0; k < 4; ++k) {
      const double su = (k < 2 ? 1.0 : -1.0) * r3, sv = (k % 2 == 0 ? 1.0 : -1.0) * r3;
      const double hz = m[6] * su + m[7] * sv + m[8];
      if (hz <= P.near) behind = true;
      const double hzc = std::max(hz, P.near);
      const double hx = (m[0] * su + m[1] * sv + m[2]) / hzc, hy = (m[3] * su + m[4] * sv + m[5]) / hzc;
      lo[0] = std::min(lo[0], hx), hi[0] = std::max(hi[0], hx);
      lo[1] = std::min(lo[1], hy), hi[1] = std::max(hi[1], hy);
    }
    int p0[2], p1[2];
    for (int a = 0; a < 2; ++a) {
      double l = behind ? 0.0 : lo[a] - 1e-3, h = behind ? double((a == 0 ? W : H) + ts) : hi[a] + 1e-3;
      l = std::min(std::max(l, -1.0), big_lim);
      h = std::min(std::max(h, -1.0), big_lim);
      p0[a] = int(std::ceil(l - 0.5));
      p1[a] = int(std::floor(h - 0.5));
    }
    if (p1[0] < 0 || p0[0] > W - 1 || p1[1] < 0 || p0[1] > H - 1 || p0[0] > p1[0] || p0[1] > p1[1]) continue;
    bb[0] = std::max(p0[0], 0), bb[1] = std::min(p1[0], W - 1);
    bb[2] = std::max(p0[1], 0), bb[3] = std::min(p1[1], H - 1);
    for (int ty = bb[2] / ts; ty <= bb[3] / ts; ++ty)
      for (int tx = bb[0] / ts; tx <= bb[1] / ts; ++tx) ++offsets[1 + ty * P.tiles_x + tx];
    total += int64_t(bb[1] / ts - bb[0] / ts + 1) * (bb[3] / ts - bb[2] / ts + 1);
  }
  const int64_t T_ = int64_t(P.tiles_x) * P.tiles_y;
  for (int64_t t = 0; t < T_; ++t) offsets[t + 1] += offsets[t];
  return total;
}

// Counting sort: splats visited in depth order append themselves to each tile they touch.
void fill_tiles(const Params& P, const int64_t* order, const int32_t* bbox, const int64_t* offsets, int64_t* ids) {
  const int64_t T_ = int64_t(P.tiles_x) * P.tiles_y;
  std::vector<int64_t> cur(offsets, offsets + T_);
  for (int64_t k = 0; k < P.N; ++k) {
    const int64_t i = order[k];
    const int32_t* bb = bbox + 4 * i;
    if (bb[0] > bb[1]) continue;
    for (int ty = bb[2] / P.ts; ty <= bb[3] / P.ts; ++ty)
      for (int tx = bb[0] / P.ts; tx <= bb[1] / P.ts; ++tx) ids[cur[ty * P.tiles_x + tx]++] = i;
  }
}

// ---- projection (mirrors project.ray_transforms) -------------------------------------------------
// cam: K (9, row-major), w2c rows 0..2 (12), centre (3). For surfel i: R = R(q / |q|),
// M = K [R_cw R e0 s_u | R_cw R e1 s_v | R_cw mean + t_cw]; normal = +-R e2 facing the camera.
// Writes M [N, 9], centre depth [N], flip [N] and vals [N, D] = (colour 3, features C, normal 3).
template <typename T>
inline void quat_rot(const T* q4, T* qn, T& len, T* R) {
  len = std::max(std::sqrt(q4[0] * q4[0] + q4[1] * q4[1] + q4[2] * q4[2] + q4[3] * q4[3]), T(1e-12));
  for (int c = 0; c < 4; ++c) qn[c] = q4[c] / len;
  const T w = qn[0], x = qn[1], y = qn[2], z = qn[3];
  R[0] = 1 - 2 * (y * y + z * z), R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z), R[4] = 1 - 2 * (x * x + z * z), R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = 1 - 2 * (x * x + y * y);
}

template <typename T>
void project_fwd(int64_t N, int C, const T* cam, const T* means, const T* quats, const T* scales, const T* colors,
                 const T* feats, T* M, T* depth, int8_t* flip, T* vals) {
  const T* K = cam;
  const T* Rt = cam + 9;
  const T* ctr = cam + 21;
  T KR[9], Kt[3];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) KR[3 * r + c] = K[3 * r] * Rt[c] + K[3 * r + 1] * Rt[4 + c] + K[3 * r + 2] * Rt[8 + c];
    Kt[r] = K[3 * r] * Rt[3] + K[3 * r + 1] * Rt[7] + K[3 * r + 2] * Rt[11];
  }
  const int D = 6 + C;
  for (int64_t i = 0; i < N; ++i) {
    T qn[4], len, R[9];
    quat_rot(quats + 4 * i, qn, len, R);
    const T* mu = means + 3 * i;
    const T su = scales[2 * i], sv = scales[2 * i + 1];
    T* m = M + 9 * i;
    for (int r = 0; r < 3; ++r) {
      m[3 * r + 0] = (KR[3 * r] * R[0] + KR[3 * r + 1] * R[3] + KR[3 * r + 2] * R[6]) * su;
      m[3 * r + 1] = (KR[3 * r] * R[1] + KR[3 * r + 1] * R[4] + KR[3 * r + 2] * R[7]) * sv;
      m[3 * r + 2] = KR[3 * r] * mu[0] + KR[3 * r + 1] * mu[1] + KR[3 * r + 2] * mu[2] + Kt[r];
    }
    depth[i] = Rt[8] * mu[0] + Rt[9] * mu[1] + Rt[10] * mu[2] + Rt[11];
    const T facing = R[2] * (mu[0] - ctr[0]) + R[5] * (mu[1] - ctr[1]) + R[8] * (mu[2] - ctr[2]);
    flip[i] = facing > 0 ? 1 : 0;
    const T sg = flip[i] ? T(-1) : T(1);
    T* v = vals + (int64_t)D * i;
    for (int c = 0; c < 3; ++c) v[c] = colors[3 * i + c];
    for (int c = 0; c < C; ++c) v[3 + c] = feats[(int64_t)C * i + c];
    v[3 + C] = sg * R[2], v[4 + C] = sg * R[5], v[5 + C] = sg * R[8];
  }
}

// dL/dR -> dL/dq (unit q) -> dL/dq (raw, through the normalization).
template <typename T>
inline void rot_quat_grad(const T* qn, T len, const T* gR, T* gq) {
  const T w = qn[0], x = qn[1], y = qn[2], z = qn[3];
  T g[4];
  g[0] = 2 * (-z * gR[1] + y * gR[2] + z * gR[3] - x * gR[5] - y * gR[6] + x * gR[7]);
  g[1] = 2 * (y * gR[1] + z * gR[2] + y * gR[3] - 2 * x * gR[4] - w * gR[5] + z * gR[6] + w * gR[7] - 2 * x * gR[8]);
  g[2] = 2 * (-2 * y * gR[0] + x * gR[1] + w * gR[2] + x * gR[3] + z * gR[5] - w * gR[6] + z * gR[7] - 2 * y * gR[8]);
  g[3] = 2 * (-2 * z * gR[0] - w * gR[1] + x * gR[2] + w * gR[3] - 2 * z * gR[4] + y * gR[5] + x * gR[6] + y * gR[7]);
  const T dot = g[0] * w + g[1] * x + g[2] * y + g[3] * z;
  const bool clamped = len <= T(1e-12);
  for (int c = 0; c < 4; ++c) gq[c] = clamped ? g[c] / len : (g[c] - qn[c] * dot) / len;
}

template <typename T>
void project_bwd(int64_t N, int C, const T* cam, const T* means, const T* quats, const T* scales, const int8_t* flip,
                 const T* gM, const T* gV, T* g_means, T* g_quats, T* g_scales) {
  const T* K = cam;
  const T* Rt = cam + 9;
  T KR[9];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) KR[3 * r + c] = K[3 * r] * Rt[c] + K[3 * r + 1] * Rt[4 + c] + K[3 * r + 2] * Rt[8 + c];
  const int D = 6 + C;
  for (int64_t i = 0; i < N; ++i) {
    T qn[4], len, R[9];
    quat_rot(quats + 4 * i, qn, len, R);
    const T* g = gM + 9 * i;  // g[3 r + c] = dL/dM[r][c]
    T ga[3], gb[3], gm[3];   // KR^T times the columns of dL/dM
    for (int c = 0; c < 3; ++c) {
      ga[c] = KR[c] * g[0] + KR[3 + c] * g[3] + KR[6 + c] * g[6];
      gb[c] = KR[c] * g[1] + KR[3 + c] * g[4] + KR[6 + c] * g[7];
      gm[c] = KR[c] * g[2] + KR[3 + c] * g[5] + KR[6 + c] * g[8];
    }
    const T su = scales[2 * i], sv = scales[2 * i + 1];
    for (int c = 0; c < 3; ++c) g_means[3 * i + c] = gm[c];
    g_scales[2 * i] = ga[0] * R[0] + ga[1] * R[3] + ga[2] * R[6];
    g_scales[2 * i + 1] = gb[0] * R[1] + gb[1] * R[4] + gb[2] * R[7];
    const T sg = flip[i] ? T(-1) : T(1);
    const T* gn = gV + (int64_t)D * i + 3 + C;
    T gR[9];
    for (int r = 0; r < 3; ++r) {
      gR[3 * r + 0] = ga[r] * su;
      gR[3 * r + 1] = gb[r] * sv;
      gR[3 * r + 2] = sg * gn[r];
    }
    rot_quat_grad(qn, len, gR, g_quats + 4 * i);
  }
}

// ---- image finishing: rgb = acc + T bg, depth = dsum / max(alpha, eps) ---------------------------
template <typename T>
void finish_fwd(int64_t P, int C, const T* vals, const T* dsum, const T* Tf, const T* bg, T* rgb, T* feat, T* nrm,
                T* depth) {
  const int D = 6 + C;
  for (int64_t p = 0; p < P; ++p) {
    const T* v = vals + p * D;
    for (int c = 0; c < 3; ++c) rgb[3 * p + c] = v[c] + Tf[p] * bg[c];
    for (int c = 0; c < C; ++c) feat[(int64_t)C * p + c] = v[3 + c];
    for (int c = 0; c < 3; ++c) nrm[3 * p + c] = v[3 + C + c];
    depth[p] = dsum[p] / std::max(T(1) - Tf[p], T(1e-10));
  }
}

template <typename T>
void finish_bwd(int64_t P, int C, const T* dsum, const T* Tf, const T* bg, const T* g_rgb, const T* g_feat,
                const T* g_nrm, const T* g_depth, const T* g_alpha, T* g_vals, T* g_dsum, T* g_alpha_eff) {
  const int D = 6 + C;
  for (int64_t p = 0; p < P; ++p) {
    T* gv = g_vals + p * D;
    T ga = g_alpha[p];
    for (int c = 0; c < 3; ++c) {
      gv[c] = g_rgb[3 * p + c];
      ga -= g_rgb[3 * p + c] * bg[c];  // d(T bg)/d(alpha) = -bg
    }
    for (int c = 0; c < C; ++c) gv[3 + c] = g_feat[(int64_t)C * p + c];
    for (int c = 0; c < 3; ++c) gv[3 + C + c] = g_nrm[3 * p + c];
    const T a = T(1) - Tf[p];
    const bool live = a > T(1e-10);
    const T ac = live ? a : T(1e-10);
    g_dsum[p] = g_depth[p] / ac;
    if (live) ga -= g_depth[p] * dsum[p] / (ac * ac);
    g_alpha_eff[p] = ga;
  }
}

Params make_params(int N, int D, int W, int H, int ts, int tiles_x, int tiles_y, int nthreads, double near,
                   double amin, double amax, double tmin, double lp) {
  return Params{N, D, W, H, ts, tiles_x, tiles_y, nthreads, near, amin, amax, tmin, lp};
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

#define GEAR_BOUND(NAME, T)                                                                                  \
  extern "C" int64_t NAME(int N, int W, int H, int ts, int tiles_x, int tiles_y, double near, double amin,      \
                          double lp, const T* M, const T* opac, int32_t* bbox, int64_t* offsets) {             \
    return bound<T>(make_params(N, 0, W, H, ts, tiles_x, tiles_y, 1, near, amin, 0, 0, lp), M, opac, bbox,      \
                    offsets);                                                                                  \
  }
GEAR_BOUND(gear_bound_f32, float)
GEAR_BOUND(gear_bound_f64, double)
extern "C" void gear_fill_tiles(int N, int W, int H, int ts, int tiles_x, int tiles_y, const int64_t* order,
                                const int32_t* bbox, const int64_t* offsets, int64_t* ids) {
  fill_tiles(make_params(N, 0, W, H, ts, tiles_x, tiles_y, 1, 0, 0, 0, 0, 0), order, bbox, offsets, ids);
}
#define GEAR_EXTRA(SFX, T)                                                                                   \
  extern "C" void gear_project_fwd_##SFX(int64_t N, int C, const T* cam, const T* means, const T* quats,         \
                                         const T* scales, const T* colors, const T* feats, T* M, T* depth,       \
                                         int8_t* flip, T* vals) {                                                \
    project_fwd<T>(N, C, cam, means, quats, scales, colors, feats, M, depth, flip, vals);                        \
  }                                                                                                              \
  extern "C" void gear_project_bwd_##SFX(int64_t N, int C, const T* cam, const T* means, const T* quats,         \
                                         const T* scales, const int8_t* flip, const T* gM, const T* gV,          \
                                         T* g_means, T* g_quats, T* g_scales) {                                  \
    project_bwd<T>(N, C, cam, means, quats, scales, flip, gM, gV, g_means, g_quats, g_scales);                   \
  }                                                                                                              \
  extern "C" void gear_finish_fwd_##SFX(int64_t P, int C, const T* vals, const T* dsum, const T* Tf, const T* bg, \
                                        T* rgb, T* feat, T* nrm, T* depth) {                                     \
    finish_fwd<T>(P, C, vals, dsum, Tf, bg, rgb, feat, nrm, depth);                                              \
  }                                                                                                              \
  extern "C" void gear_finish_bwd_##SFX(int64_t P, int C, const T* dsum, const T* Tf, const T* bg,               \
                                        const T* g_rgb, const T* g_feat, const T* g_nrm, const T* g_depth,      \
                                        const T* g_alpha, T* g_vals, T* g_dsum, T* g_alpha_eff) {                \
    finish_bwd<T>(P, C, dsum, Tf, bg, g_rgb, g_feat, g_nrm, g_depth, g_alpha, g_vals, g_dsum, g_alpha_eff);      \
  }
GEAR_EXTRA(f32, float)
GEAR_EXTRA(f64, double)
GEAR_FWD(gear_raster_fwd_f32, float)
GEAR_FWD(gear_raster_fwd_f64, double)
GEAR_BWD(gear_raster_bwd_f32, float)
GEAR_BWD(gear_raster_bwd_f64, double)

extern "C" int gear_raster_abi_version() { return 5; }
