#pragma once
/// Translation-only depth odometry against the static scene (docs/estimation.md, "World velocity from depth
/// odometry").
///
/// Two consecutive depth frames 0 → 1 with known attitudes `q_TB0`, `q_TB1` (T: gravity aligned, world axes). Only
/// the camera translation is unknown. Camera poses in T: `R_TCk = R_TBk R_BC`, origins `c_k = p_k + R_TBk t_BC`.
/// A static point seen at `P0` (C0) is at `P1 = R_10 P0 + t` in C1, with `R_10 = R_TC1ᵀ R_TC0` and
/// `t = −R_TC1ᵀ (c_1 − c_0)`.
///
/// Method: projective point-to-plane alignment (Gauss–Newton in the 3 unknowns of `t`). Frame 0 is sampled on a
/// `stride_px` grid; each valid, continuous sample gets its surface normal `n0` from its ±`normal_step_px`
/// neighbours. Per iteration `P1` is projected into frame 1 (nearest pixel), back-projected there as `Q1`, and
///   `r = (R_10 n0) · (P1 − Q1)`,   `∂r/∂t = (R_10 n0)ᵀ`,
/// weighted by `1/σ²` with `σ² = σ(z0)² + σ(z1)²`, `σ(z) = noise_floor_m + noise_coeff · z²` (stereo), Huber on
/// `r/σ`, residuals beyond the gate rejected. A weak Gaussian prior (`prior_std_m`) around the caller's guess keeps
/// unobserved directions (a lone plane, a lone post) at the guess; the data information `Λ = Σ w n nᵀ / σ²` is
/// reported so a filter can fuse only what was observed.
///
/// Output: the displacement of the body origin (IMU) `Δp_T = p_1 − p_0` in T axes, its information and
/// covariance, inlier counts, a status. Buffers are sized in the constructor; `estimate` does not allocate.

#include <Eigen/Core>
#include <vector>

#include "nova/geometry/camera.hpp"
#include "nova/geometry/frames.hpp"
#include "nova/geometry/quaternion.hpp"
#include "nova/perception/image.hpp"

namespace nova {
namespace estimation {

struct DepthOdometrySettings {
  int stride_px = 4;              ///< block size: both frames are averaged over stride × stride blocks (px)
  int normal_step_px = 2;         ///< normals from the blocks at ± this many blocks
  int max_points = 5000;          ///< at most this many frame-0 samples: every k-th block, k the smallest that fits
  double min_depth_m = 0.3;       ///< samples outside [min, max] are not used (both frames)
  double max_depth_m = 12.0;      ///< beyond it stereo noise (∝ z²) swamps a frame-to-frame motion
  double max_depth_jump = 0.05;   ///< a neighbour differing by more than this fraction of z is a discontinuity
  double min_incidence = 0.15;    ///< |cos| between the normal and the ray below this: grazing, not used
  double noise_floor_m = 0.005;   ///< σ(z) = floor + coeff z² (m)
  double noise_coeff = 0.003;     ///< 1/m; stereo σ_d / (f_x B): D455 0.08–0.1 px / (325 px · 0.095 m)
  double huber_k = 2.0;           ///< Huber threshold on r/σ
  double gate_sigma = 6.0;        ///< |r| > gate_sigma σ (and > the shrinking gate) is an outlier
  double initial_gate_m = 0.6;    ///< gate of the first iteration (m), halved each iteration down to the σ gate
  int max_iterations = 8;
  double convergence_m = 1e-4;    ///< stop when the step is shorter (m)
  int min_inliers = 40;           ///< fewer inliers: kTooFewPoints
  double prior_std_m = 0.1;       ///< std of the prior around the guess (m per frame pair; 3 m/s at 30 Hz)
  double min_information = 1e3;   ///< smallest eigenvalue of Λ (1/m²) for kOk, else kDegenerate
  double normal_consistency = 0.0;  ///< min |cos| between the ±normal_step and ±1-block normals (0: no check)
  /// Guess-independence probe (0: off): a second Gauss–Newton starts `probe_m` away from the guess along the two
  /// least-informed directions of Λ; a direction whose result keeps more than `max_guess_retained` of that offset
  /// follows its guess, not the data (translation along a ground plane seen from above, a corridor's walls), and
  /// its information is removed from `information_T`. Without it such a direction reported 1e3–1e4 /m² of
  /// "information" while returning half the true motion from half the motion as its guess (docs/estimation.md).
  double probe_m = 0.15;
  double max_guess_retained = 0.25;  ///< in [0, 1]

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

enum class DepthOdometryStatus : int {
  kOk = 0,             ///< all three directions observed
  kDegenerate = 1,     ///< some direction observed less than min_information: Δp_T there stays near the guess
  kTooFewPoints = 2,   ///< fewer than min_inliers inliers; Δp_T is the guess
  kInvalidInput = 3,   ///< wrong map size, non-finite attitude or guess; Δp_T is zero
};

const char* to_string(DepthOdometryStatus status);

struct DepthOdometryResult {
  DepthOdometryStatus status = DepthOdometryStatus::kInvalidInput;
  Vec3 delta_p_T = Vec3::Zero();     ///< body-origin displacement p_1 − p_0, T axes (m)
  Vec3 delta_c_T = Vec3::Zero();     ///< camera-origin displacement c_1 − c_0, T axes (m)
  Mat3 information_T = Mat3::Zero(); ///< Λ of the data alone on Δp_T (1/m²), T axes
  Mat3 covariance_T = Mat3::Zero();  ///< (Λ + prior)⁻¹ (m²)
  Vec3 information_eigenvalues = Vec3::Zero();  ///< of Λ, ascending (1/m²)
  /// Per eigen-direction of the data's Λ (ascending, as information_eigenvalues before the probe), the fraction
  /// of the probe's offset that the probe's result kept: ≈ 0 observed, ≈ 1 the guess; 0 where not probed.
  Vec3 guess_retained = Vec3::Zero();
  int probe_removed = 0;  ///< directions whose information the probe removed (0–2)
  int n_samples = 0;      ///< valid, continuous, non-grazing frame-0 samples
  int n_inliers = 0;      ///< of those, associated and inside the gate at the solution
  int iterations = 0;
  double rms_residual_m = 0.0;  ///< RMS of the inlier point-to-plane residuals (m)
  double time_us = 0.0;         ///< wall time of estimate()

  bool usable() const { return status == DepthOdometryStatus::kOk || status == DepthOdometryStatus::kDegenerate; }
};

/// The camera model and settings are fixed at construction (maps must be K.height × K.width).
class DepthOdometry {
 public:
  DepthOdometry(const geometry::PinholeIntrinsics& K, const geometry::CameraExtrinsics& E,
                const DepthOdometrySettings& settings = DepthOdometrySettings());

  /// Frame 0 → frame 1. `delta_p_T_guess`: the expected body displacement (e.g. v̂_W Δt) and the prior's mean.
  /// `exclude0` / `exclude1`: pixels of independently moving things (the target's box) in each frame; empty
  /// rects exclude nothing.
  const DepthOdometryResult& estimate(const perception::ImageView& depth0, const Quat& q_TB0,
                                      const perception::ImageView& depth1, const Quat& q_TB1,
                                      const Vec3& delta_p_T_guess = Vec3::Zero(),
                                      const perception::PixelRect& exclude0 = perception::PixelRect(),
                                      const perception::PixelRect& exclude1 = perception::PixelRect());

  /// The same with frame 0 = the frame 1 of the previous call (its block averages are kept: each depth map is
  /// averaged once in a stream). Before any call: kInvalidInput, and `depth1` is kept for the next call.
  const DepthOdometryResult& estimate_next(const perception::ImageView& depth1, const Quat& q_TB0, const Quat& q_TB1,
                                           const Vec3& delta_p_T_guess = Vec3::Zero(),
                                           const perception::PixelRect& exclude0 = perception::PixelRect(),
                                           const perception::PixelRect& exclude1 = perception::PixelRect());

  /// Keep `depth` as the next estimate_next's frame 0 without estimating (a frame with no usable pair).
  /// False (nothing kept) on a size mismatch.
  bool set_last(const perception::ImageView& depth);

  const DepthOdometrySettings& settings() const { return settings_; }
  const geometry::PinholeIntrinsics& intrinsics() const { return K_; }
  const DepthOdometryResult& result() const { return result_; }

 private:
  struct Sample {
    Eigen::Vector3f p;  ///< R_10 P0 (C1 axes, m)
    Eigen::Vector3f n;  ///< R_10 n0 (unit)
    float var0;         ///< σ(z0)² (m²)
  };

  const DepthOdometryResult& run(const perception::ImageView* depth0_or_last, const Quat& q_TB0,
                                 const perception::ImageView& depth1, const Quat& q_TB1, const Vec3& delta_p_T_guess,
                                 const perception::PixelRect& exclude0, const perception::PixelRect& exclude1);
  /// Accumulates H, g over the samples at t (C1). Returns the inlier count; `sq` the sum of squared residuals.
  int accumulate(const perception::PixelRect& exclude1, const Vec3& t, double gate_m, Mat3& H, Vec3& g,
                 double& sq) const;
  /// The frame-0 surface samples (points and normals of the valid blocks, rotated into C1 by R_10) into samples_;
  /// returns their count.
  int collect_samples(const Mat3& R_10, const perception::PixelRect& exclude0);
  /// Gauss–Newton on the translation t (C1) from t_guess with the prior weight lp; H, g, sq of the last pass, the
  /// iterations run and the inlier gate it ended with (halved each iteration).
  Vec3 gauss_newton(const perception::PixelRect& exclude1, const Vec3& t_guess, double lp, Mat3& H, Vec3& g,
                    double& sq, int& iterations, double& gate) const;
  /// The result of the estimate t (C1) with its Gauss–Newton H and sq over n_in inliers: the displacements in T,
  /// information and covariance (prior weight lp) rotated into T, and the observability status.
  void report_estimate(const Mat3& R_TC1, const Vec3& lever, const Vec3& t, const Mat3& H, double lp, double sq,
                       int n_in);
  /// The probe (settings.probe_m): H with the information of the directions that follow their guess removed;
  /// fills guess_retained / probe_removed.
  Mat3 probed_information(const perception::PixelRect& exclude1, const Vec3& t_guess, const Vec3& t, const Mat3& H,
                          double lp);
  /// Mean of the valid depths of each stride × stride block (0 when fewer than 3/4 are valid).
  void downsample(const perception::ImageView& depth, std::vector<float>& out);

  geometry::PinholeIntrinsics K_;
  geometry::CameraExtrinsics E_;
  DepthOdometrySettings settings_;
  int stride_ = 4;
  int cw_ = 0, ch_ = 0;            ///< block grid
  int step_ = 1;                   ///< frame-0 samples on every step_-th block
  bool has_last_ = false;          ///< coarse0_ holds the previous call's frame 1
  double block_var_ = 1.0;         ///< variance factor of a block mean (1 / stride²)
  std::vector<float> coarse0_, coarse1_;
  std::vector<float> row_value_, row_count_;  ///< per-pixel sums over a block row
  std::vector<Sample> samples_;
  int n_samples_ = 0;
  DepthOdometryResult result_;
};

}  // namespace estimation
}  // namespace nova
