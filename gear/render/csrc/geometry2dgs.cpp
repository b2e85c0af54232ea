// 2DGS CPU renderer, geometry side: projection (quaternion -> ray transform, normals) and its
// backward, exact screen bounds + tile binning, and image finishing (background, depth / alpha).
// Mirrors gear/render/project.py and the end of gear/render/api.py.
#include "common.h"

namespace {
using namespace gear2dgs;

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

}  // namespace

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
