#include "datasets/render.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <sstream>
#include <thread>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "sim/strain.h"

namespace drapelab::datasets {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kBandRows = 8;         // pixel rows per rasterisation band
constexpr double kNearZ_m = 1e-3;    // triangles with a vertex closer than this are skipped
constexpr double kInsideEps = 1e-9;  // barycentric slack: adjacent triangles overlap, never crack

// ---------------------------------------------------------------------------------------------
// Lens model: OpenCV's distortion in normalised coordinates (same formula as ProjectPoint).

struct Lens {
  double fx, fy, cx, cy, skew;
  double k[14] = {0};
  bool distorted = false;

  explicit Lens(const CameraIntrinsics& c) {
    fx = c.K(0, 0);
    fy = c.K(1, 1);
    cx = c.K(0, 2);
    cy = c.K(1, 2);
    skew = c.K(0, 1);
    for (int i = 0; i < c.distortion.size() && i < 14; ++i) {
      k[i] = c.distortion[i];
      distorted = distorted || k[i] != 0.0;
    }
  }
  void Distort(double x, double y, double* xd, double* yd) const {
    const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const double radial =
        (1 + k[0] * r2 + k[1] * r4 + k[4] * r6) / (1 + k[5] * r2 + k[6] * r4 + k[7] * r6);
    *xd = x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x) + k[8] * r2 + k[9] * r4;
    *yd = y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y + k[10] * r2 + k[11] * r4;
  }
  /// Pixel → distorted normalised coordinates (K⁻¹).
  void Unproject(double px, double py, double* xd, double* yd) const {
    *yd = (py - cy) / fy;
    *xd = (px - cx - skew * *yd) / fx;
  }
  void Project(double xd, double yd, double* px, double* py) const {
    *px = fx * xd + skew * yd + cx;
    *py = fy * yd + cy;
  }
  /// Solves Distort(x, y) = (xd, yd) by Newton's method from (x, y); returns false if it fails.
  bool Undistort(double xd, double yd, double* x, double* y) const {
    constexpr double h = 1e-7;
    for (int it = 0; it < 30; ++it) {
      double fx0, fy0;
      Distort(*x, *y, &fx0, &fy0);
      const double rx = fx0 - xd, ry = fy0 - yd;
      if (std::abs(rx) < 1e-14 && std::abs(ry) < 1e-14) return true;
      double ax, ay, bx, by, cx0, cy0, dx, dy;
      Distort(*x + h, *y, &ax, &ay);
      Distort(*x - h, *y, &bx, &by);
      Distort(*x, *y + h, &cx0, &cy0);
      Distort(*x, *y - h, &dx, &dy);
      const double j00 = (ax - bx) / (2 * h), j10 = (ay - by) / (2 * h);
      const double j01 = (cx0 - dx) / (2 * h), j11 = (cy0 - dy) / (2 * h);
      const double det = j00 * j11 - j01 * j10;
      if (!(std::abs(det) > 1e-12)) return false;
      *x -= (j11 * rx - j01 * ry) / det;
      *y -= (-j10 * rx + j00 * ry) / det;
    }
    double fx0, fy0;
    Distort(*x, *y, &fx0, &fy0);
    return std::abs(fx0 - xd) < 1e-10 && std::abs(fy0 - yd) < 1e-10;
  }
};

/// The exact viewing ray (x/z, y/z) of every pixel centre on the lattice [−1, W] × [−1, H];
/// rays of sub-pixel positions are interpolated bilinearly (the inverse distortion is smooth).
class RayField {
 public:
  RayField(const CameraIntrinsics& intrinsics, int width, int height)
      : lens_(intrinsics), width_(width), height_(height) {
    if (!lens_.distorted) return;
    const int lw = width + 2, lh = height + 2;
    table_.resize(2 * static_cast<size_t>(lw) * lh);
    for (int ly = 0; ly < lh; ++ly) {
      double x = 0, y = 0;
      for (int lx = 0; lx < lw; ++lx) {
        double xd, yd;
        lens_.Unproject(lx - 1, ly - 1, &xd, &yd);
        if (lx == 0) {
          x = xd;
          y = yd;
        }
        if (!lens_.Undistort(xd, yd, &x, &y)) {
          x = xd;
          y = yd;
          if (!lens_.Undistort(xd, yd, &x, &y)) {
            x = y = kNaN;  // outside the invertible region of the lens model: renders background
          }
        }
        const size_t i = 2 * (static_cast<size_t>(ly) * lw + lx);
        table_[i] = x;
        table_[i + 1] = y;
        if (!std::isfinite(x)) x = xd, y = yd;
      }
    }
  }
  void Ray(double px, double py, double* x, double* y) const {
    if (!lens_.distorted) {
      lens_.Unproject(px, py, x, y);
      return;
    }
    const int lw = width_ + 2;
    const double gx = std::clamp(px + 1, 0.0, width_ + 1 - 1e-9);
    const double gy = std::clamp(py + 1, 0.0, height_ + 1 - 1e-9);
    const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
    const double tx = gx - ix, ty = gy - iy;
    const double* r0 = &table_[2 * (static_cast<size_t>(iy) * lw + ix)];
    const double* r1 = r0 + 2 * lw;
    *x = (1 - ty) * ((1 - tx) * r0[0] + tx * r0[2]) + ty * ((1 - tx) * r1[0] + tx * r1[2]);
    *y = (1 - ty) * ((1 - tx) * r0[1] + tx * r0[3]) + ty * ((1 - tx) * r1[1] + tx * r1[3]);
  }
  const Lens& lens() const { return lens_; }

 private:
  Lens lens_;
  int width_, height_;
  std::vector<double> table_;  // (W+2)(H+2) × (x, y)
};

// ---------------------------------------------------------------------------------------------
// Triangles of one view in normalised image coordinates.

struct ViewTriangle {
  int vertex[3];
  double A[3], B[3], C[3];  // barycentric b_i(x, y) = A_i x + B_i y + C_i, (x, y) normalised
  double inv_z[3];          // 1 / Z_i, 1/m
  double footprint_uv_m;    // rest-uv length per unit of normalised image length, m
  double px_min, px_max, py_min, py_max;  // pixel bounding box (distorted), with margin
};

struct ViewGeometry {
  std::vector<Vector3d> xyz_in_camera;  // per vertex, m
  std::vector<ViewTriangle> triangles;
};

ViewGeometry SetUpView(const ClothMesh& mesh, const RigidTransform& camera_from_world,
                       const Lens& lens) {
  ViewGeometry g;
  const int n = mesh.num_vertices();
  g.xyz_in_camera.resize(n);
  for (int i = 0; i < n; ++i)
    g.xyz_in_camera[i] = camera_from_world * Vector3d(mesh.xyz.row(i).transpose());
  g.triangles.reserve(mesh.num_triangles());
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    ViewTriangle tri;
    double x[3], y[3];
    bool ok = true;
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.triangles(t, c);
      tri.vertex[c] = v;
      const Vector3d& p = g.xyz_in_camera[v];
      if (!mesh.valid[v] || !(p.z() > kNearZ_m)) ok = false;
      x[c] = p.x() / p.z();
      y[c] = p.y() / p.z();
      tri.inv_z[c] = 1.0 / p.z();
    }
    if (!ok) continue;
    const double area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
    if (!(std::abs(area2) > 1e-16)) continue;  // seen edge-on
    for (int c = 0; c < 3; ++c) {
      const int a = (c + 1) % 3, b = (c + 2) % 3;
      tri.A[c] = (y[a] - y[b]) / area2;
      tri.B[c] = (x[b] - x[a]) / area2;
      tri.C[c] = (x[a] * y[b] - x[b] * y[a]) / area2;
    }
    const int v0 = tri.vertex[0], v1 = tri.vertex[1], v2 = tri.vertex[2];
    const Vector2d e1 = mesh.uv.row(v1) - mesh.uv.row(v0), e2 = mesh.uv.row(v2) - mesh.uv.row(v0);
    const double area_uv2 = std::abs(e1.x() * e2.y() - e1.y() * e2.x());
    tri.footprint_uv_m = std::sqrt(area_uv2 / std::abs(area2));
    // Pixel bounding box: the vertices and edge midpoints (edges are straight in normalised
    // coordinates, gently curved in pixels), plus a 1.5 px margin for the curvature.
    tri.px_min = tri.py_min = std::numeric_limits<double>::infinity();
    tri.px_max = tri.py_max = -std::numeric_limits<double>::infinity();
    for (int c = 0; c < 6; ++c) {
      double qx, qy;
      if (c < 3) {
        qx = x[c], qy = y[c];
      } else {
        qx = 0.5 * (x[c - 3] + x[(c - 2) % 3]);
        qy = 0.5 * (y[c - 3] + y[(c - 2) % 3]);
      }
      double xd = qx, yd = qy, px, py;
      if (lens.distorted) lens.Distort(qx, qy, &xd, &yd);
      lens.Project(xd, yd, &px, &py);
      tri.px_min = std::min(tri.px_min, px);
      tri.px_max = std::max(tri.px_max, px);
      tri.py_min = std::min(tri.py_min, py);
      tri.py_max = std::max(tri.py_max, py);
    }
    const double margin = lens.distorted ? 1.5 : 0.01;
    tri.px_min -= margin;
    tri.py_min -= margin;
    tri.px_max += margin;
    tri.py_max += margin;
    if (!std::isfinite(tri.px_min + tri.px_max + tri.py_min + tri.py_max)) continue;
    g.triangles.push_back(tri);
  }
  return g;
}

// ---------------------------------------------------------------------------------------------
// Shading inputs shared by all views.

/// Area-weighted vertex normals in the world frame (orientation from the uv winding).
std::vector<Vector3d> VertexNormals(const ClothMesh& mesh) {
  std::vector<Vector3d> normals(mesh.num_vertices(), Vector3d::Zero());
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const int a = mesh.triangles(t, 0), b = mesh.triangles(t, 1), c = mesh.triangles(t, 2);
    if (!mesh.valid[a] || !mesh.valid[b] || !mesh.valid[c]) continue;
    const Vector3d pa = mesh.xyz.row(a).transpose();
    const Vector3d n = (Vector3d(mesh.xyz.row(b).transpose()) - pa)
                           .cross(Vector3d(mesh.xyz.row(c).transpose()) - pa);
    normals[a] += n;
    normals[b] += n;
    normals[c] += n;
  }
  for (Vector3d& n : normals) {
    const double len = n.norm();
    n = len > 0 ? Vector3d(n / len) : Vector3d(0, 0, 1);
  }
  return normals;
}

/// Per-vertex light visibility in [0, 1] from an orthographic shadow map along the key light,
/// percentage-closer filtered over a disk of radius `softness_m` (Williams 1978; Reeves et al.
/// 1987). 1 = lit.
std::vector<float> VertexShadow(const ClothMesh& mesh, const std::vector<Vector3d>& normals,
                                const Vector3d& to_light, double softness_m) {
  const int n = mesh.num_vertices();
  std::vector<float> lit(n, 1.0f);
  const Vector3d l = to_light.normalized();
  const Vector3d e1 =
      (std::abs(l.x()) < 0.9 ? Vector3d::UnitX() : Vector3d::UnitY()).cross(l).normalized();
  const Vector3d e2 = l.cross(e1);
  std::vector<Vector3d> q(n);  // (s, t, height towards the light)
  double s_min = 1e300, s_max = -1e300, t_min = 1e300, t_max = -1e300, mean_edge = 0.0;
  for (int i = 0; i < n; ++i) {
    if (!mesh.valid[i]) continue;
    const Vector3d p = mesh.xyz.row(i).transpose();
    q[i] = Vector3d(p.dot(e1), p.dot(e2), p.dot(l));
    s_min = std::min(s_min, q[i].x());
    s_max = std::max(s_max, q[i].x());
    t_min = std::min(t_min, q[i].y());
    t_max = std::max(t_max, q[i].y());
  }
  if (!(s_max > s_min && t_max > t_min)) return lit;
  int counted = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const int a = mesh.triangles(t, 0), b = mesh.triangles(t, 1);
    if (!mesh.valid[a] || !mesh.valid[b]) continue;
    mean_edge += (mesh.xyz.row(a) - mesh.xyz.row(b)).norm();
    ++counted;
  }
  mean_edge = counted ? mean_edge / counted : 0.01;
  const double texel = std::max(0.4 * mean_edge, std::max(s_max - s_min, t_max - t_min) / 2048.0);
  const double margin = softness_m + 2 * texel;
  s_min -= margin;
  t_min -= margin;
  const int ms = static_cast<int>(std::ceil((s_max - s_min + margin) / texel)) + 1;
  const int mt = static_cast<int>(std::ceil((t_max - t_min + margin) / texel)) + 1;
  std::vector<float> height(static_cast<size_t>(ms) * mt, -std::numeric_limits<float>::infinity());
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const int v[3] = {mesh.triangles(t, 0), mesh.triangles(t, 1), mesh.triangles(t, 2)};
    if (!mesh.valid[v[0]] || !mesh.valid[v[1]] || !mesh.valid[v[2]]) continue;
    double x[3], y[3];
    for (int c = 0; c < 3; ++c) {
      x[c] = (q[v[c]].x() - s_min) / texel;
      y[c] = (q[v[c]].y() - t_min) / texel;
    }
    const double area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
    if (!(std::abs(area2) > 1e-12)) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({x[0], x[1], x[2]}))));
    const int x1 = std::min(ms - 1, static_cast<int>(std::ceil(std::max({x[0], x[1], x[2]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({y[0], y[1], y[2]}))));
    const int y1 = std::min(mt - 1, static_cast<int>(std::ceil(std::max({y[0], y[1], y[2]}))));
    for (int yy = y0; yy <= y1; ++yy) {
      for (int xx = x0; xx <= x1; ++xx) {
        const double b0 = ((x[1] - xx) * (y[2] - yy) - (x[2] - xx) * (y[1] - yy)) / area2;
        const double b1 = ((x[2] - xx) * (y[0] - yy) - (x[0] - xx) * (y[2] - yy)) / area2;
        const double b2 = 1 - b0 - b1;
        if (b0 < -1e-6 || b1 < -1e-6 || b2 < -1e-6) continue;
        const float h = static_cast<float>(b0 * q[v[0]].z() + b1 * q[v[1]].z() + b2 * q[v[2]].z());
        float& cell = height[static_cast<size_t>(yy) * ms + xx];
        cell = std::max(cell, h);
      }
    }
  }
  const int r = std::max(1, static_cast<int>(std::lround(softness_m / texel)));
  for (int i = 0; i < n; ++i) {
    if (!mesh.valid[i]) continue;
    const double cx = (q[i].x() - s_min) / texel, cy = (q[i].y() - t_min) / texel;
    const int ix = static_cast<int>(std::lround(cx)), iy = static_cast<int>(std::lround(cy));
    // Slope-scaled bias: the surface itself rises by up to |tan θ| per texel across the kernel.
    const double cos_t = std::max(0.15, std::abs(normals[i].dot(l)));
    const double bias = 2e-3 + (r + 1) * texel * std::sqrt(1 - cos_t * cos_t) / cos_t;
    int total = 0, lit_count = 0;
    for (int dy = -r; dy <= r; ++dy) {
      for (int dx = -r; dx <= r; ++dx) {
        if (dx * dx + dy * dy > r * r) continue;
        const int xx = ix + dx, yy = iy + dy;
        ++total;
        if (xx < 0 || yy < 0 || xx >= ms || yy >= mt) {
          ++lit_count;
          continue;
        }
        if (q[i].z() + bias >= height[static_cast<size_t>(yy) * ms + xx]) ++lit_count;
      }
    }
    lit[i] = static_cast<float>(lit_count) / total;
  }
  return lit;
}

// ---------------------------------------------------------------------------------------------
// One view.

struct ViewImages {
  cv::Mat color;  // CV_32FC3, linear BGR in [0, 1] before blur/noise
  cv::Mat depth;  // CV_32FC1, m, NaN off the cloth
  cv::Mat mask;   // CV_8UC1
};

struct ShadeInputs {
  const ClothMesh* mesh;
  const Pattern* pattern;
  const RenderOptions* options;
  std::vector<Vector3d> normals_in_camera;
  const std::vector<float>* shadow;
  Vector3d to_light_in_camera;
};

ViewImages RenderView(const ViewGeometry& view, const RayField& rays, const ShadeInputs& in,
                      int width, int height, int num_threads) {
  const RenderOptions& opt = *in.options;
  const int S = opt.supersampling;
  const int num_bands = (height + kBandRows - 1) / kBandRows;
  std::vector<std::vector<int>> bins(num_bands);
  for (int t = 0; t < static_cast<int>(view.triangles.size()); ++t) {
    const ViewTriangle& tri = view.triangles[t];
    if (tri.px_max < -0.5 || tri.px_min > width - 0.5 || tri.py_max < -0.5 ||
        tri.py_min > height - 0.5)
      continue;
    const int b0 =
        std::clamp(static_cast<int>(std::floor((tri.py_min + 0.5) / kBandRows)), 0, num_bands - 1);
    const int b1 =
        std::clamp(static_cast<int>(std::floor((tri.py_max + 0.5) / kBandRows)), 0, num_bands - 1);
    for (int b = b0; b <= b1; ++b) bins[b].push_back(t);
  }
  ViewImages out;
  out.color.create(height, width, CV_32FC3);
  out.depth.create(height, width, CV_32FC1);
  out.mask.create(height, width, CV_8UC1);
  const ClothMesh& mesh = *in.mesh;
  const Pattern& pattern = *in.pattern;
  const float background = static_cast<float>(opt.background);
  const double wrap = opt.key_wrap, inv_samples = 1.0 / (S * S);
  const int centre = S / 2;

  std::atomic<int> next_band{0};
  auto worker = [&]() {
    const int sw = width * S, sh = kBandRows * S;
    std::vector<double> ray_x(static_cast<size_t>(sw) * sh), ray_y(ray_x.size());
    std::vector<float> zbuf(ray_x.size()), bary1(ray_x.size()), bary2(ray_x.size());
    std::vector<int> tri_id(ray_x.size());
    PatternSampler sampler(pattern);
    for (int band = next_band++; band < num_bands; band = next_band++) {
      const int y0 = band * kBandRows, rows = std::min(kBandRows, height - y0);
      const int srows = rows * S, sy0 = y0 * S;
      for (int sy = 0; sy < srows; ++sy) {
        const double py = (sy0 + sy + 0.5) / S - 0.5;
        for (int sx = 0; sx < sw; ++sx) {
          const size_t i = static_cast<size_t>(sy) * sw + sx;
          rays.Ray((sx + 0.5) / S - 0.5, py, &ray_x[i], &ray_y[i]);
        }
      }
      std::fill(zbuf.begin(), zbuf.begin() + static_cast<size_t>(srows) * sw, kInf);
      std::fill(tri_id.begin(), tri_id.begin() + static_cast<size_t>(srows) * sw, -1);
      // Visibility pass.
      for (int t : bins[band]) {
        const ViewTriangle& tri = view.triangles[t];
        const int sx_a = std::max(0, static_cast<int>(std::ceil((tri.px_min + 0.5) * S - 0.5)));
        const int sx_b =
            std::min(sw - 1, static_cast<int>(std::floor((tri.px_max + 0.5) * S - 0.5)));
        const int sy_a =
            std::max(0, static_cast<int>(std::ceil((tri.py_min + 0.5) * S - 0.5)) - sy0);
        const int sy_b =
            std::min(srows - 1, static_cast<int>(std::floor((tri.py_max + 0.5) * S - 0.5)) - sy0);
        for (int sy = sy_a; sy <= sy_b; ++sy) {
          const size_t row = static_cast<size_t>(sy) * sw;
          for (int sx = sx_a; sx <= sx_b; ++sx) {
            const size_t i = row + sx;
            const double x = ray_x[i], y = ray_y[i];
            const double b0 = tri.A[0] * x + tri.B[0] * y + tri.C[0];
            const double b1 = tri.A[1] * x + tri.B[1] * y + tri.C[1];
            const double b2 = tri.A[2] * x + tri.B[2] * y + tri.C[2];
            if (b0 < -kInsideEps || b1 < -kInsideEps || b2 < -kInsideEps) continue;
            const double inv_z = b0 * tri.inv_z[0] + b1 * tri.inv_z[1] + b2 * tri.inv_z[2];
            const float z = static_cast<float>(1.0 / inv_z);
            if (z < zbuf[i]) {
              zbuf[i] = z;
              tri_id[i] = t;
              bary1[i] = static_cast<float>(b1);
              bary2[i] = static_cast<float>(b2);
            }
          }
        }
      }
      // Shading pass. The colour of sample i, the pattern box-filtered over ±h_albedo in uv.
      auto shade = [&](size_t i, double h_albedo, double h_fluff) -> Vector3d {
        const ViewTriangle& tri = view.triangles[tri_id[i]];
        const double b1 = bary1[i], b2 = bary2[i], b0 = 1.0 - b1 - b2;
        // Perspective-correct weights: screen barycentrics divided by depth, renormalised.
        const double z = zbuf[i];
        const double w0 = b0 * tri.inv_z[0] * z, w1 = b1 * tri.inv_z[1] * z,
                     w2 = b2 * tri.inv_z[2] * z;
        const int v0 = tri.vertex[0], v1 = tri.vertex[1], v2 = tri.vertex[2];
        const double u = w0 * mesh.uv(v0, 0) + w1 * mesh.uv(v1, 0) + w2 * mesh.uv(v2, 0);
        const double v = w0 * mesh.uv(v0, 1) + w1 * mesh.uv(v1, 1) + w2 * mesh.uv(v2, 1);
        Vector3d n = w0 * in.normals_in_camera[v0] + w1 * in.normals_in_camera[v1] +
                     w2 * in.normals_in_camera[v2];
        // Two-sided: the normal of the side facing the camera.
        if (n.x() * ray_x[i] + n.y() * ray_y[i] + n.z() > 0) n = -n;
        const double len = n.norm();
        const double cos_l = len > 0 ? n.dot(in.to_light_in_camera) / len : 0.0;
        const double diffuse = std::max(0.0, (cos_l + wrap) / (1 + wrap));
        double lit = 1.0;
        if (in.shadow) lit = w0 * (*in.shadow)[v0] + w1 * (*in.shadow)[v1] + w2 * (*in.shadow)[v2];
        const double light = opt.ambient + opt.key_intensity * diffuse * lit;
        return sampler.Color(u, v, h_albedo, h_fluff) * light;
      };
      const double fx = rays.lens().fx;
      for (int r = 0; r < rows; ++r) {
        cv::Vec3f* color_row = out.color.ptr<cv::Vec3f>(y0 + r);
        float* depth_row = out.depth.ptr<float>(y0 + r);
        uint8_t* mask_row = out.mask.ptr<uint8_t>(y0 + r);
        for (int px = 0; px < width; ++px) {
          const size_t ci = static_cast<size_t>(r * S + centre) * sw + px * S + centre;
          const int tc = tri_id[ci];
          // A pixel covered by one smooth piece of cloth (every sample within 0.2 mm of the
          // plane of the centre sample's triangle: no silhouette, no occlusion edge) is shaded
          // once at its centre with the pattern box-filtered over the whole pixel — the average
          // of the S² sub-pixel box filters for a locally affine map (multisampling). Other
          // pixels average S² individually shaded samples.
          bool flat = tc >= 0;
          if (flat) {
            const ViewTriangle& t = view.triangles[tc];
            for (int a = 0; a < S && flat; ++a) {
              const size_t row = static_cast<size_t>(r * S + a) * sw + px * S;
              for (int b = 0; b < S; ++b) {
                const size_t i = row + b;
                if (tri_id[i] < 0) {
                  flat = false;
                  break;
                }
                const double x = ray_x[i], y = ray_y[i];
                const double inv_z = (t.A[0] * x + t.B[0] * y + t.C[0]) * t.inv_z[0] +
                                     (t.A[1] * x + t.B[1] * y + t.C[1]) * t.inv_z[1] +
                                     (t.A[2] * x + t.B[2] * y + t.C[2]) * t.inv_z[2];
                if (!(std::abs(1.0 / inv_z - zbuf[i]) < 2e-4)) {
                  flat = false;
                  break;
                }
              }
            }
          }
          if (flat) {
            const double h_sample = 0.5 * view.triangles[tc].footprint_uv_m / (fx * S);
            const Vector3d c = shade(ci, h_sample * S, h_sample);
            color_row[px] = cv::Vec3f(static_cast<float>(c[0]), static_cast<float>(c[1]),
                                      static_cast<float>(c[2]));
          } else {
            double acc[3] = {0, 0, 0};
            for (int a = 0; a < S; ++a) {
              const size_t row = static_cast<size_t>(r * S + a) * sw + px * S;
              for (int b = 0; b < S; ++b) {
                const size_t i = row + b;
                if (tri_id[i] < 0) {
                  acc[0] += background;
                  acc[1] += background;
                  acc[2] += background;
                  continue;
                }
                // Footprint half-width in uv: half the sample spacing mapped onto the cloth.
                const double h = 0.5 * view.triangles[tri_id[i]].footprint_uv_m / (fx * S);
                const Vector3d c = shade(i, h, h);
                acc[0] += c[0];
                acc[1] += c[1];
                acc[2] += c[2];
              }
            }
            color_row[px] = cv::Vec3f(static_cast<float>(acc[0] * inv_samples),
                                      static_cast<float>(acc[1] * inv_samples),
                                      static_cast<float>(acc[2] * inv_samples));
          }
          depth_row[px] = tc >= 0 ? zbuf[ci] : std::numeric_limits<float>::quiet_NaN();
          mask_row[px] = tc >= 0 ? 1 : 0;
        }
      }
    }
  };
  std::vector<std::thread> threads;
  for (int k = 1; k < num_threads; ++k) threads.emplace_back(worker);
  worker();
  for (auto& th : threads) th.join();
  return out;
}

/// splitmix64 of the pixel's identity → deterministic, thread-independent noise.
inline uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

cv::Mat Finish(const cv::Mat& color, const RenderOptions& opt, int view_index) {
  cv::Mat blurred;
  if (opt.blur_sigma_px > 0) {
    cv::GaussianBlur(color, blurred, cv::Size(0, 0), opt.blur_sigma_px, opt.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  } else {
    blurred = color;
  }
  cv::Mat out(color.rows, color.cols, CV_8UC3);
  const double sigma = opt.noise_sigma_dn;
  const uint64_t base = Mix(opt.seed ^ Mix(0xD1B54A32D192ED03ull + view_index));
  for (int y = 0; y < color.rows; ++y) {
    const cv::Vec3f* src = blurred.ptr<cv::Vec3f>(y);
    cv::Vec3b* dst = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < color.cols; ++x) {
      const uint64_t pixel =
          Mix(base ^ (static_cast<uint64_t>(y) << 32 | static_cast<uint32_t>(x)));
      for (int c = 0; c < 3; ++c) {
        double value = 255.0 * src[x][c];
        if (sigma > 0) {
          // Irwin–Hall: the sum of four 16-bit uniforms of the pixel/channel hash, scaled to
          // unit variance — Gaussian to within 1 % in the body, bounded at ±3.46 σ.
          const uint64_t h = Mix(pixel + c);
          const double sum = static_cast<double>((h & 0xFFFF) + ((h >> 16) & 0xFFFF) +
                                                 ((h >> 32) & 0xFFFF) + (h >> 48));
          value += sigma * (sum / 65536.0 - 2.0) * 1.7320508075688772;
        }
        dst[x][c] = static_cast<uint8_t>(std::clamp(std::lround(value), 0L, 255L));
      }
    }
  }
  return out;
}

/// Uniform bucket grid over 2-D boxes for point queries.
class BoxGrid {
 public:
  BoxGrid(double x0, double y0, double x1, double y1, int cells)
      : x0_(x0), y0_(y0), nx_(cells), ny_(cells) {
    sx_ = cells / std::max(x1 - x0, 1e-12);
    sy_ = cells / std::max(y1 - y0, 1e-12);
    buckets_.resize(static_cast<size_t>(nx_) * ny_);
  }
  void Insert(int id, double bx0, double by0, double bx1, double by1) {
    const int i0 = Cx(bx0), i1 = Cx(bx1), j0 = Cy(by0), j1 = Cy(by1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) buckets_[static_cast<size_t>(j) * nx_ + i].push_back(id);
  }
  const std::vector<int>& Query(double x, double y) const {
    return buckets_[static_cast<size_t>(Cy(y)) * nx_ + Cx(x)];
  }

 private:
  int Cx(double x) const {
    return std::clamp(static_cast<int>(std::floor((x - x0_) * sx_)), 0, nx_ - 1);
  }
  int Cy(double y) const {
    return std::clamp(static_cast<int>(std::floor((y - y0_) * sy_)), 0, ny_ - 1);
  }
  double x0_, y0_, sx_, sy_;
  int nx_, ny_;
  std::vector<std::vector<int>> buckets_;
};

/// Positions of grid intersections on the mesh (validated), from their rest uv (world frame; NaN
/// when the intersection is not on a valid triangle), and the mesh's tangents there, ∂xyz/∂u and
/// ∂xyz/∂v of the triangle it lies on (N×3, dimensionless; NaN likewise).
MatrixX3d LocateOnMesh(const ClothMesh& mesh, const MatrixX2d& uv, MatrixX3d* d_xyz_du,
                       MatrixX3d* d_xyz_dv) {
  MatrixX3d xyz = MatrixX3d::Constant(uv.rows(), 3, kNaN);
  d_xyz_du->setConstant(uv.rows(), 3, kNaN);
  d_xyz_dv->setConstant(uv.rows(), 3, kNaN);
  if (mesh.num_triangles() == 0) return xyz;
  const Vector2d lo = mesh.uv.colwise().minCoeff(), hi = mesh.uv.colwise().maxCoeff();
  const int cells = std::clamp(static_cast<int>(std::sqrt(mesh.num_triangles() / 2.0)), 1, 512);
  BoxGrid grid(lo.x(), lo.y(), hi.x(), hi.y(), cells);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    Vector2d a = mesh.uv.row(mesh.triangles(t, 0)), b = a;
    for (int c = 1; c < 3; ++c) {
      a = a.cwiseMin(Vector2d(mesh.uv.row(mesh.triangles(t, c))));
      b = b.cwiseMax(Vector2d(mesh.uv.row(mesh.triangles(t, c))));
    }
    grid.Insert(t, a.x(), a.y(), b.x(), b.y());
  }
  for (int k = 0; k < uv.rows(); ++k) {
    const Vector2d p = uv.row(k).transpose();
    for (int t : grid.Query(p.x(), p.y())) {
      const int v0 = mesh.triangles(t, 0), v1 = mesh.triangles(t, 1), v2 = mesh.triangles(t, 2);
      const Vector2d a = mesh.uv.row(v0), b = mesh.uv.row(v1), c = mesh.uv.row(v2);
      const double area2 = (b - a).x() * (c - a).y() - (c - a).x() * (b - a).y();
      if (area2 == 0) continue;
      const double l1 = ((p - a).x() * (c - a).y() - (c - a).x() * (p - a).y()) / area2;
      const double l2 = ((b - a).x() * (p - a).y() - (p - a).x() * (b - a).y()) / area2;
      const double l0 = 1 - l1 - l2;
      if (l0 < -1e-9 || l1 < -1e-9 || l2 < -1e-9) continue;
      if (!mesh.valid[v0] || !mesh.valid[v1] || !mesh.valid[v2]) break;
      xyz.row(k) = l0 * mesh.xyz.row(v0) + l1 * mesh.xyz.row(v1) + l2 * mesh.xyz.row(v2);
      const sim::TriangleDeformation def = sim::ComputeTriangleDeformation(
          a, b, c, mesh.xyz.row(v0).transpose(), mesh.xyz.row(v1).transpose(),
          mesh.xyz.row(v2).transpose());
      d_xyz_du->row(k) = def.w_u.transpose();
      d_xyz_dv->row(k) = def.w_v.transpose();
      break;
    }
  }
  return xyz;
}

/// Pixels, visibility and foreshortening of world points in one camera (see CornerTruth), with
/// the mesh's tangents at the points (LocateOnMesh).
void ProjectAndTestVisibility(const MatrixX3d& xyz_world, const ClothMesh& mesh,
                              const MatrixX3d& d_xyz_du, const MatrixX3d& d_xyz_dv,
                              const RigidTransform& camera_from_world, const CameraIntrinsics& intr,
                              int width, int height, MatrixX2d* px, VectorXu8* visible,
                              MatrixX2d* across_px_per_m) {
  const Lens lens(intr);
  const ViewGeometry view = SetUpView(mesh, camera_from_world, lens);
  const int n = static_cast<int>(xyz_world.rows());
  px->setConstant(n, 2, kNaN);
  visible->setZero(n);
  across_px_per_m->setConstant(n, 2, kNaN);
  // Image Jacobian of the rest (u,v) → pixel map on each point's triangle (central differences
  // of the projection, lens distortion included), and from it the image width across a line of
  // constant u (of constant v) per metre of u (of v): |det J| / |∂px/∂v| (|det J| / |∂px/∂u|).
  for (int k = 0; k < n; ++k) {
    if (!xyz_world.row(k).allFinite() || !d_xyz_du.row(k).allFinite()) continue;
    const Vector3d d_xyz_d_uv[2] = {d_xyz_du.row(k).transpose(), d_xyz_dv.row(k).transpose()};
    const Vector3d p = Vector3d(xyz_world.row(k).transpose());
    constexpr double kStep_m = 1e-4;
    Matrix2d J;
    bool ok = true;
    for (int axis = 0; axis < 2 && ok; ++axis) {
      Vector2d hi, lo;
      ok = ProjectPoint(intr, camera_from_world * (p + kStep_m * d_xyz_d_uv[axis]), &hi) &&
           ProjectPoint(intr, camera_from_world * (p - kStep_m * d_xyz_d_uv[axis]), &lo);
      J.col(axis) = (hi - lo) / (2 * kStep_m);
    }
    if (!ok) continue;
    const double det = std::abs(J.determinant());
    if (J.col(1).norm() > 0) (*across_px_per_m)(k, 0) = det / J.col(1).norm();
    if (J.col(0).norm() > 0) (*across_px_per_m)(k, 1) = det / J.col(0).norm();
  }
  // Bucket the triangles by their normalised-coordinate boxes for the occlusion ray casts.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  std::vector<Eigen::Vector4d> boxes(view.triangles.size());
  for (size_t t = 0; t < view.triangles.size(); ++t) {
    const ViewTriangle& tri = view.triangles[t];
    Eigen::Vector4d box(1e300, 1e300, -1e300, -1e300);
    for (int c = 0; c < 3; ++c) {
      const Vector3d& p = view.xyz_in_camera[tri.vertex[c]];
      box[0] = std::min(box[0], p.x() / p.z());
      box[1] = std::min(box[1], p.y() / p.z());
      box[2] = std::max(box[2], p.x() / p.z());
      box[3] = std::max(box[3], p.y() / p.z());
    }
    boxes[t] = box;
    x0 = std::min(x0, box[0]);
    y0 = std::min(y0, box[1]);
    x1 = std::max(x1, box[2]);
    y1 = std::max(y1, box[3]);
  }
  if (view.triangles.empty()) x0 = y0 = 0, x1 = y1 = 1;
  const int cells = std::clamp(static_cast<int>(std::sqrt(view.triangles.size() / 2.0)), 1, 256);
  BoxGrid grid(x0, y0, x1, y1, cells);
  for (size_t t = 0; t < boxes.size(); ++t)
    grid.Insert(static_cast<int>(t), boxes[t][0], boxes[t][1], boxes[t][2], boxes[t][3]);
  constexpr double kOcclusionTolerance_m = 1e-3;
  for (int k = 0; k < n; ++k) {
    if (!xyz_world.row(k).allFinite()) continue;
    const Vector3d p = camera_from_world * Vector3d(xyz_world.row(k).transpose());
    Vector2d q;
    if (!ProjectPoint(intr, p, &q)) continue;
    px->row(k) = q.transpose();
    if (!(q.x() >= -0.5 && q.x() < width - 0.5 && q.y() >= -0.5 && q.y() < height - 0.5)) continue;
    const double x = p.x() / p.z(), y = p.y() / p.z();
    // Depth at which the ray through p first meets the cloth; occluded if clearly in front.
    const double z_limit = p.z() - kOcclusionTolerance_m * p.z() / p.norm();
    bool occluded = false;
    for (int t : grid.Query(x, y)) {
      const ViewTriangle& tri = view.triangles[t];
      const double b0 = tri.A[0] * x + tri.B[0] * y + tri.C[0];
      const double b1 = tri.A[1] * x + tri.B[1] * y + tri.C[1];
      const double b2 = tri.A[2] * x + tri.B[2] * y + tri.C[2];
      if (b0 < -kInsideEps || b1 < -kInsideEps || b2 < -kInsideEps) continue;
      const double z = 1.0 / (b0 * tri.inv_z[0] + b1 * tri.inv_z[1] + b2 * tri.inv_z[2]);
      if (z < z_limit) {
        occluded = true;
        break;
      }
    }
    (*visible)[k] = occluded ? 0 : 1;
  }
}

int ThreadCount(int requested) {
  if (requested > 0) return requested;
  return std::max(1u, std::thread::hardware_concurrency());
}

}  // namespace

bool RenderOptions::IsValid(std::string* error) const {
  std::ostringstream e;
  if (supersampling < 1 || supersampling > 7 || supersampling % 2 == 0)
    e << "supersampling must be odd in [1, 7], got " << supersampling;
  else if (!(ambient >= 0 && ambient <= 2))
    e << "ambient must be in [0, 2], got " << ambient;
  else if (!(key_intensity >= 0 && key_intensity <= 2))
    e << "key_intensity must be in [0, 2], got " << key_intensity;
  else if (!key_direction_world.allFinite() || key_direction_world.norm() == 0)
    e << "key_direction_world must be finite and non-zero";
  else if (!(key_wrap >= 0 && key_wrap < 1))
    e << "key_wrap must be in [0, 1), got " << key_wrap;
  else if (!(shadow_softness_m >= 0 && shadow_softness_m < 1))
    e << "shadow_softness_m must be in [0, 1), got " << shadow_softness_m;
  else if (!(background >= 0 && background <= 1))
    e << "background must be in [0, 1], got " << background;
  else if (!(blur_sigma_px >= 0 && blur_sigma_px <= 10))
    e << "blur_sigma_px must be in [0, 10], got " << blur_sigma_px;
  else if (!(noise_sigma_dn >= 0 && noise_sigma_dn <= 64))
    e << "noise_sigma_dn must be in [0, 64], got " << noise_sigma_dn;
  else if (num_threads < 0 || num_threads > 256)
    e << "num_threads must be in [0, 256], got " << num_threads;
  if (e.str().empty()) return true;
  if (error) *error = e.str();
  return false;
}

void RenderOptions::Check(const std::string& what) const {
  std::string error;
  DRAPELAB_CHECK_INPUT(IsValid(&error), what << ": " << error);
}

CornerTruth ComputeCornerTruth(const ClothMesh& mesh, const GridSpec& grid, const StereoRig& rig) {
  mesh.Validate("corner truth mesh");  // no degenerate rest triangle (LocateOnMesh's tangents)
  grid.Validate("pattern grid");
  CornerTruth truth;
  const int n = grid.num_intersections();
  truth.ij.resize(n, 2);
  truth.uv.resize(n, 2);
  for (int j = 0; j < grid.num_v; ++j) {
    for (int i = 0; i < grid.num_u; ++i) {
      const int k = i + grid.num_u * j;
      truth.ij.row(k) << i, j;
      truth.uv.row(k) = grid.RestUv(i, j).transpose();
    }
  }
  MatrixX3d d_xyz_du, d_xyz_dv;
  const MatrixX3d xyz_world = LocateOnMesh(mesh, truth.uv, &d_xyz_du, &d_xyz_dv);
  truth.xyz.resize(n, 3);
  for (int k = 0; k < n; ++k) {
    if (xyz_world.row(k).allFinite()) {
      truth.xyz.row(k) = (rig.left_from_world * Vector3d(xyz_world.row(k).transpose())).transpose();
    } else {
      truth.xyz.row(k).setConstant(kNaN);
    }
  }
  ProjectAndTestVisibility(xyz_world, mesh, d_xyz_du, d_xyz_dv, rig.CameraFromWorld(0),
                           rig.left.intrinsics, rig.image_width, rig.image_height, &truth.px_left,
                           &truth.visible_left, &truth.across_px_per_m_left);
  ProjectAndTestVisibility(xyz_world, mesh, d_xyz_du, d_xyz_dv, rig.CameraFromWorld(1),
                           rig.right.intrinsics, rig.image_width, rig.image_height, &truth.px_right,
                           &truth.visible_right, &truth.across_px_per_m_right);
  if (rig.third) {
    ProjectAndTestVisibility(xyz_world, mesh, d_xyz_du, d_xyz_dv, rig.CameraFromWorld(2),
                             rig.third->intrinsics, rig.image_width, rig.image_height,
                             &truth.px_third, &truth.visible_third, &truth.across_px_per_m_third);
  }
  return truth;
}

StereoRender RenderStereo(const ClothMesh& mesh, const Pattern& pattern, const StereoRig& rig,
                          const RenderOptions& options) {
  mesh.Validate("render mesh");
  pattern.Validate("pattern");
  rig.Validate("rig");
  options.Check("render options");
  const int num_threads = ThreadCount(options.num_threads);
  const std::vector<Vector3d> normals = VertexNormals(mesh);
  const Vector3d to_light = options.key_direction_world.normalized();
  std::vector<float> shadow;
  if (options.shadows) shadow = VertexShadow(mesh, normals, to_light, options.shadow_softness_m);

  StereoRender result;
  const int num_views = (rig.third && options.render_third) ? 3 : 2;
  for (int view_index = 0; view_index < num_views; ++view_index) {
    const RigidTransform camera_from_world = rig.CameraFromWorld(view_index);
    const CameraIntrinsics& intr = rig.Camera(view_index).intrinsics;
    const RayField rays(intr, rig.image_width, rig.image_height);
    const ViewGeometry view = SetUpView(mesh, camera_from_world, rays.lens());
    ShadeInputs in;
    in.mesh = &mesh;
    in.pattern = &pattern;
    in.options = &options;
    in.shadow = options.shadows ? &shadow : nullptr;
    in.to_light_in_camera = camera_from_world.R * to_light;
    in.normals_in_camera.resize(normals.size());
    for (size_t i = 0; i < normals.size(); ++i)
      in.normals_in_camera[i] = camera_from_world.R * normals[i];
    ViewImages images = RenderView(view, rays, in, rig.image_width, rig.image_height, num_threads);
    cv::Mat finished = Finish(images.color, options, view_index);
    if (view_index == 0) {
      result.left = finished;
      result.depth_left = images.depth;
      result.mask_left = images.mask;
    } else if (view_index == 1) {
      result.right = finished;
      result.depth_right = images.depth;
      result.mask_right = images.mask;
    } else {
      result.third = finished;
    }
  }
  result.corners = ComputeCornerTruth(mesh, pattern.grid, rig);
  result.mesh_in_left = mesh;
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    result.mesh_in_left.xyz.row(i) =
        (rig.left_from_world * Vector3d(mesh.xyz.row(i).transpose())).transpose();
  }
  result.calibration = rig.Calibration();
  return result;
}

}  // namespace drapelab::datasets
