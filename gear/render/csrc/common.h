// Shared declarations of the compiled 2DGS CPU renderer (raster2dgs.cpp, geometry2dgs.cpp).
#pragma once
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

namespace gear2dgs {

struct Params {
  int N, D, W, H, ts, tiles_x, tiles_y, nthreads;
  double near, alpha_min, alpha_max, t_min, lowpass;
};

inline Params make_params(int N, int D, int W, int H, int ts, int tiles_x, int tiles_y, int nthreads, double near,
                          double amin, double amax, double tmin, double lp) {
  return Params{N, D, W, H, ts, tiles_x, tiles_y, nthreads, near, amin, amax, tmin, lp};
}

template <typename T>
inline void cross3(const T* a, const T* b, T* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

}  // namespace gear2dgs
