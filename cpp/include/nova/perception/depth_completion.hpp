#pragma once
/// Depth completion (seed: "Depth Estimation"): fit the stereo absolute disparity `Δ_abs = f·B / (D + ε)` with a
/// quadratic in the monocular relative disparity, `Δ_abs ≈ a·Δ_rel² + b·Δ_rel + c` (θ* of the seed), on valid
/// stereo pixels only, then complete the whole map: `Δ_com = a·Δ_rel² + b·Δ_rel + c`, `D_com = f·B / (Δ_com + ε)`.
///
/// Beyond the seed: a speckle filter on the stereo depth, Huber IRLS against stereo outliers, an exponential
/// average of (a, b, c) across frames, and explicit degenerate cases (too few pixels, a Δ_rel without spread,
/// singular normal equations, a mapping not increasing over the observed Δ_rel range) that keep the last good
/// coefficients or fall back to a linear fit, as reported in FitReport. No branch is decided by the sign of a
/// quantity that is zero up to rounding: spread and monotonicity are compared with tolerances scaled to the data.

#include <cstddef>
#include <cstdint>
#include <vector>

#include "nova/perception/image.hpp"
#include "nova/perception/speckle_filter.hpp"

namespace nova {
namespace perception {

namespace detail {
struct Moments;  ///< the fit's weighted normal equations (depth_completion.cpp)
}

enum class RobustLoss { None, Huber };

/// Outcome of this frame's fit.
enum class FitStatus {
  Ok,            ///< the quadratic fit was accepted
  TooFewPixels,   ///< fewer than min_valid_px valid stereo pixels
  RankDeficient,  ///< Δ_rel (nearly) constant over the fit pixels: relative spread below min_relative_spread
  Singular,       ///< the quadratic's normal equations are singular although Δ_rel spreads (e.g. two Δ_rel levels)
  NonMonotonic,   ///< the quadratic falls by more than flat_tolerance over [min Δ_rel, max Δ_rel]
};

/// Where the coefficients applied this frame come from.
enum class CoefficientSource {
  Fit,             ///< this frame's quadratic (smoothed)
  LinearFallback,  ///< this frame's linear fit a = 0 (smoothed), after a singular or non-monotonic quadratic
  LastGood,        ///< the previous frame's coefficients, unchanged
  None,            ///< no coefficients yet: the completed map is all invalid (0)
};

const char* to_string(FitStatus s);
const char* to_string(CoefficientSource s);
const char* to_string(RobustLoss s);

struct DepthCompletionSettings {
  double fx = 325.2;            ///< focal length f (px)
  double baseline_m = 0.095;    ///< stereo baseline B (m); D455: 95 mm
  double epsilon = 1e-6;        ///< ε of Δ = f·B / (D + ε)
  double min_depth_m = 0.3;     ///< valid stereo range and clamp range of the completed depth (m)
  double max_depth_m = 20.0;
  int min_valid_px = 200;       ///< fewer valid stereo pixels → keep the last good coefficients
  SpeckleSettings speckle;
  RobustLoss robust = RobustLoss::Huber;
  double huber_delta_px = 1.0;  ///< Huber threshold on the disparity residual (px)
  int robust_iterations = 3;    ///< IRLS re-weightings after the plain least-squares fit
  int robust_max_px = 20000;    ///< IRLS runs on the fit pixels among every ⌈n_fit / robust_max_px⌉-th image pixel
  double smoothing_alpha = 0.1; ///< θ ← (1 − α) θ + α θ_frame; 1 = no smoothing
  /// The fit (speckle filter, normal equations, IRLS) runs on every fit_stride-th pixel of every fit_stride-th row
  /// (speckle max_px and min_valid_px scaled by 1 / fit_stride²); the completion is applied to every pixel.
  /// 1 = the full-resolution fit (default).
  int fit_stride = 1;
  /// Scaled normal equations with λ_min / λ_max below this are singular. An exactly rank-deficient system (two
  /// Δ_rel levels for three coefficients) gives λ_min / λ_max ≈ 1e-16 (double rounding), 4 decades below.
  double singular_rcond = 1e-12;
  /// (max Δ_rel − min Δ_rel) / max(|min Δ_rel|, |max Δ_rel|) of the fit pixels below this is RankDeficient: the
  /// range then holds fewer than ≈ 840 float32 steps (2⁻²³ relative), too few to observe a slope and a curvature;
  /// no coefficients come from such a frame. A real scene's Δ_rel spreads by 1e-2 or more.
  double min_relative_spread = 1e-4;
  /// The fitted mapping counts as increasing (Ok) when min(slope at the ends of the observed Δ_rel range) × that
  /// range ≥ −flat_tolerance × mean Δ_abs: it may fall by at most this fraction of the mean disparity across the
  /// whole range (a flat fit, a wall at constant depth, is valid; ±1e-15 coefficients never decide). 1 % of
  /// disparity is 1 % of depth.
  double flat_tolerance = 1e-2;

  void validate() const;
};

/// (a, b, c) of `Δ_abs = a·Δ_rel² + b·Δ_rel + c`.
struct DisparityPolynomial {
  double a = 0.0, b = 0.0, c = 0.0;
  double operator()(double r) const { return (a * r + b) * r + c; }
};

struct FitReport {
  FitStatus status = FitStatus::TooFewPixels;
  CoefficientSource source = CoefficientSource::None;
  DisparityPolynomial applied;   ///< coefficients used to complete this frame (smoothed)
  DisparityPolynomial frame_fit; ///< this frame's own fit (meaningful when status is Ok or NonMonotonic)
  /// RMS of Δ_abs − applied(Δ_rel) over the valid stereo pixels (px), in closed form from the unweighted normal
  /// equations; 0 when there are none or no coefficients.
  double residual_px = 0.0;
  int n_valid = 0;               ///< stereo pixels that entered the fit (of the decimated image when fit_stride > 1)
  int n_speckle = 0;             ///< stereo pixels removed by the speckle filter
  int n_completed = 0;           ///< valid pixels of the completed map
  double rel_min = 0.0, rel_max = 0.0;  ///< observed Δ_rel range of the fit pixels
  bool has_coefficients() const { return source != CoefficientSource::None; }
};

/// One instance per camera stream (it holds the smoothed coefficients). Buffers are sized on the first frame (and
/// again only if the image size changes); `complete` does not allocate otherwise.
class DepthCompletion {
 public:
  explicit DepthCompletion(const DepthCompletionSettings& settings = DepthCompletionSettings());

  /// Complete one frame. `stereo_depth` and `rel_disparity` have the same size as `out`; invalid output pixels
  /// are 0. Never throws on pixel values (NaN, inf, negatives are invalid pixels).
  FitReport complete(const ImageView& stereo_depth, const ImageView& rel_disparity, const MutableImageView& out);

  /// Forget the smoothed coefficients.
  void reset();

  const DepthCompletionSettings& settings() const { return settings_; }
  bool has_coefficients() const { return has_theta_; }
  const DisparityPolynomial& coefficients() const { return theta_; }

 private:
  /// What one frame's fit works on.
  struct FitInputs {
    ImageView fit_d, fit_r;            ///< the stereo depth and Δ_rel of the fit (decimated when fit_stride > 1)
    SpeckleFilter* speckle = nullptr;
    int min_valid = 0;                 ///< min_valid_px, scaled to the fit image
    double shift = 0.0;                ///< the first fit pixel's Δ_rel: the fit is in u = Δ_rel − shift
    std::ptrdiff_t m = 0;              ///< fit pixels
    float rmin = 0.0f, rmax = 0.0f;    ///< their Δ_rel range
  };
  /// The fit's working image: `src` itself, or every fit_stride-th pixel of every fit_stride-th row (into `buf`).
  ImageView fit_image(const ImageView& src, std::vector<float>& buf) const;
  /// This frame's coefficients in u (fit_u) from the unweighted moments, with the status and the source in `rep`;
  /// false when the frame gives none (too few pixels, rank-deficient, or no increasing fit).
  bool fit_frame(const FitInputs& in, detail::Moments plain, FitReport& rep, DisparityPolynomial& fit_u);
  /// Huber IRLS from fit_u; `mom` ends as the last weighted moments. False when they become singular.
  bool huber_refit(const SpeckleFilter& speckle, const ImageView& fit_d, const ImageView& fit_r, std::ptrdiff_t m,
                   double shift, DisparityPolynomial& fit_u, detail::Moments& mom);
  /// θ ← (1 − α) θ + α f, or θ = f on the first good frame.
  void smooth(const DisparityPolynomial& f);

  DepthCompletionSettings settings_;
  SpeckleFilter speckle_;
  SpeckleFilter speckle_sub_;            ///< the filter of the fit_stride-decimated image
  std::vector<float> sub_d_, sub_r_;     ///< the decimated stereo depth and relative disparity (fit_stride > 1)
  bool has_theta_ = false;
  DisparityPolynomial theta_;
  std::vector<double> irls_u_, irls_y_;  ///< the IRLS subsample (capacity kept across frames)
};

}  // namespace perception
}  // namespace nova
