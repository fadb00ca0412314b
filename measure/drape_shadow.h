#pragma once
/// The Cusick drape coefficient measured from a stereo capture of a drape tester seen from above
/// (Cusick 1968, J. Text. Inst. 59, 253–260; ISO 9073-9, BS 5058): no printed grid is needed.
///
///   DC = (A_s − A_d) / (A_D − A_d)
///
/// A_s is the area of the specimen's shadow on the support disk's plane, A_d = π (d_disk / 2)²
/// and A_D = π (d_specimen / 2)² are the disk's and the flat specimen's areas (the standard's
/// 180 mm and 300 mm by default). The plane is the specimen's flat top, where it lies on the
/// disk: the largest plane among the cloth's 3D points (RANSAC, then least squares). The shadow
/// is the union of the depth map's pixel triangles (every 2×2 block of the silhouette's pixels,
/// also across a depth step: a triangle between a fold and the cloth seen beside it projects
/// into a sliver between their shadows) and of the outline pixels' squares
/// (CaptureDrapeOptions::outline_pixel_footprint), projected along that plane's normal,
/// rasterised as the simulator rasterises a simulated drape (core/shadow.h), and taken within its
/// outline (holes filled), as Cusick's traced outline measures it. The nodes are counted on the
/// outline about the flat top's centre (CountShadowNodes).
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "core/shadow.h"
#include "core/stereo_calibration.h"
#include "core/types.h"

namespace drapelab::measure {

struct CaptureDrapeOptions {
  double specimen_diameter_m = 0.300;  ///< the flat specimen's diameter, m (ISO 9073-9: 300 mm)
  double disk_diameter_m = 0.180;      ///< the support disk's diameter, m (ISO 9073-9: 180 mm)
  double resolution_m = 0.5e-3;        ///< the shadow raster's cell, m
  /// A point lies on the flat top when within this distance of its plane, m (stereo depth
  /// noise at 1 m is a fraction of a millimetre).
  double plane_inlier_m = 0.002;
  int ransac_iterations = 400;  ///< plane hypotheses (deterministic)
  /// The silhouette is the capture's mask united with the colour image's cloth segmentation
  /// (capture::SegmentCloth with its defaults, not requiring depth; where the capture's mask has
  /// pixels, only its parts that touch them): stereo matching leaves the
  /// steep hanging walls without depth, and capture's mask keeps only pixels with depth. The
  /// silhouette's pixels without depth take their neighbours' (a top view's shadow moves by
  /// only Δz · tan θ for a depth error Δz, θ the ray's angle from the normal). false: the
  /// capture's mask alone (a manual mask that leaves something bright out).
  bool silhouette_from_colour = true;
  /// With silhouette_from_colour, the silhouette grows by up to this many rings of pixels whose
  /// grey (the brightest of the three channels, so that saturated print counts as bright) lies
  /// above the midpoint between the background's level and the cloth's beside them (the outline
  /// at half intensity).
  int outline_growth_px = 3;
  /// The silhouette's outline pixels (those with an 8-neighbour that is not on the cloth) cast
  /// their whole footprint, the pixel's square at its own depth, and not only the triangles
  /// between pixel centres, whose outline runs half a pixel inside the silhouette's. Needs the
  /// calibration (the rays through the pixel's corners); without it only the centres' triangles.
  bool outline_pixel_footprint = true;
  /// Throws InputError naming the field unless diameters and distances are positive and finite,
  /// the specimen larger than the disk, the resolution at most the disk's diameter / 50 and the
  /// iterations ≥ 1.
  void Check() const;
};

struct CaptureDrape {
  double coefficient = 0;       ///< DC, dimensionless (× 100: the percentage usually quoted)
  double shadow_area_m2 = 0;    ///< A_s, m² (holes within the outline included)
  double filled_area_m2 = 0;    ///< of A_s, the part only the hole filling added, m²
  double specimen_area_m2 = 0;  ///< A_D = π (d_specimen / 2)², m²
  double disk_area_m2 = 0;      ///< A_d = π (d_disk / 2)², m²
  int nodes = 0;                ///< the outline's nodes (folds)
  /// The outline's radius about the flat top's centre in 360 sectors of 1°: element k covers the
  /// angles [k°, k + 1°) from e1 (the camera's x axis) towards e2 (image-up), m. The drape profile
  /// (its nodes' sizes and places); 0 in a sector the shadow does not reach.
  std::vector<double> radius_profile_m;
  double radius_mean_m = 0, radius_min_m = 0, radius_max_m = 0;  ///< over the 360 sectors, m
  Vector3d plane_point_m = Vector3d::Zero();  ///< the flat top's centroid, left camera frame, m
  Vector3d plane_normal = Vector3d::UnitZ();  ///< its unit normal, towards the camera
  double plane_rms_m = 0;          ///< RMS distance of the flat top's points from the plane, m
  double flat_area_m2 = 0;         ///< the surface area of the flat top (its pixel triangles), m²
  int64_t cloth_pixels = 0;        ///< pixels of the silhouette (see silhouette_from_colour)
  int64_t pixels_with_depth = 0;   ///< of those, with depth of their own
  int64_t pixels_from_colour = 0;  ///< of those, added by the colour segmentation
  /// Of those, left out for lying outside the space the specimen can take: from its flat top to
  /// (d_specimen − d_disk) / 2 below it, within its radius of the flat top's centre, ± 1 cm.
  int64_t pixels_off_specimen = 0;
  /// The shadow's outer outline, m.
  double outline_length_m = 0;
  /// Where the image puts the silhouette, to within a pixel: the outline's length times a pixel's
  /// footprint there (Z / f), m². The shadow measured can be that much too small or too large.
  double outline_uncertainty_m2 = 0;
  /// Cloth the camera cannot see: below the outline, inside the silhouette's cone of rays, no
  /// lower than the specimen can hang (its radius beyond the disk's edge below the disk's plane).
  /// The shadow can be larger than shadow_area_m2 by up to this, m²: a perspective camera over
  /// the centre sees the outline's top, where Cusick's parallel light casts the whole drape.
  double hidden_area_bound_m2 = 0;
  /// DC of the shadow less outline_uncertainty_m2, and of the shadow plus it and
  /// hidden_area_bound_m2: the interval the drape's DC lies in.
  double coefficient_lower = 0;
  double coefficient_upper = 0;
  /// The shadow on the plane, about plane_point_m; e1 is the left camera's x axis projected onto
  /// the plane, e2 = plane_normal × e1 (image-up when the camera looks down on the disk).
  ShadowRaster shadow;
  cv::Mat silhouette;   ///< CV_8UC1 on the capture's grid, 255 = the cloth measured
  std::string warning;  ///< non-empty when the result is doubtful, saying why
};

/// DC of the drape in `capture` (colour, depth and mask on the left image grid; the colour for
/// the silhouette, see silhouette_from_colour), whose pixels are back-projected with `calib` (or
/// capture.points when calib is null: the silhouette's pixels without depth are then left out,
/// and `warning` says so). Throws InputError for a capture without depth or mask, or
/// without the calibration or points, or with images of different sizes, and FailureError when
/// the silhouette has fewer than 100 pixels with depth, no plane is found, the shadow is larger
/// than the flat specimen by more than the outline's uncertainty (DC > 1: no drape tester seen
/// from above, a wrong specimen diameter, or a mask that holds more than the cloth), or smaller
/// than the disk even with the outline's uncertainty and the hidden cloth added (DC < 0: no
/// tester seen from above, a wrong disk diameter or calibration), or when more than half of the
/// silhouette's pixels lie outside the space the specimen can take.
CaptureDrape CusickDrapeFromCapture(const capture::Capture& capture, const StereoCalibration* calib,
                                    const CaptureDrapeOptions& options = CaptureDrapeOptions());

/// A top view of the result (BGR, `size_px` square, the left camera's x axis to the right and
/// image-up up): the shadow in grey, the disk's and the flat specimen's circles about the flat
/// top's centre, the DC with its interval and the node count written in, and a 10 cm scale bar.
cv::Mat DrawCaptureDrape(const CaptureDrape& drape, int size_px = 800);

/// The capture's colour image (BGR) with the silhouette the shadow was measured from outlined in
/// magenta and the capture's own mask in green where they differ.
cv::Mat DrawSilhouette(const capture::Capture& capture, const CaptureDrape& drape);

}  // namespace drapelab::measure
