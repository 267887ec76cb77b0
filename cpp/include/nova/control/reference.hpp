#pragma once
/// Object-centric reference for the NMPC (seed "Reference generation"). Everything in the target frame T
/// (origin at the target, z up).
///
/// * goal: horizontal distance d_safe from the target along the horizontal line of sight target → robot,
///   height `vertical_offset` above the target;
/// * ramp: p̄_xy(t) = α_h p_xy + (1 − α_h) goal_xy with α_h = (1 − t/T)² (t < T, else 0),
///         p̄_z(t)  = α_v p_z  + (1 − α_v) goal_z  with α_v = 1 − t/T (t < T, else 0), T = ramp time;
///   evaluated at the current time and held over the horizon (all N+1 rows equal; evaluating α per node at
///   t + k·dt overshot d_safe by 0.24 m on a 10 m step, holding it 0.06 m with RTI, see docs/control.md);
/// * yaw: ψ̄ = ψ − atan((x − cx)/fx) from the target's pixel column x (without a pixel: the line of sight
///   atan2(−p_y, −p_x)); q̄ is the yaw-only quaternion on the same hemisphere as q_TB (q̄·q ≥ 0), so the double
///   cover q ≡ −q never asks for a full turn;
/// * v̄ = 0, ω̄ = 0;
/// * disturbance feed-forward (optional `a_dist_T`, m/s² in T): the relative acceleration the NMPC's model does
///   not contain (the target's own acceleration, rotor drag, wind, mass error), assumed constant over the
///   horizon. The model's prediction then misses ½ a t² in position and a t in velocity, so node k (t_k = k·dt)
///   is shifted: p̄_k = p̄ − ½ a t_k², v̄_k = −a t_k, and q̄ tilts the thrust axis along a_thr = −a − g (yaw kept):
///   the model tracking the shifted reference is the real vehicle tracking the goal (offset-free while a is
///   estimated well). a = 0 gives the rows above exactly.
/// * `extra_height` (m) is added to `vertical_offset` (the pipeline's field-of-view term).
/// * `goal_direction` (T, horizontal, any non-zero length): the goal's bearing from the target instead of the line
///   of sight, still at d_safe (the pipeline's goal on the target's trail, docs/control.md); zero keeps the seed's
///   line of sight.

#include <Eigen/Core>

#include "nova/control/quadrotor.hpp"

namespace nova {
namespace control {

using RefMatrix = Eigen::Matrix<double, Eigen::Dynamic, kNx, Eigen::RowMajor>;  ///< (N+1)×13 rows x̄_k

struct ReferenceSettings {
  double d_safe = 6.0;           ///< m, horizontal distance kept from the target
  double ramp_s = 1.0;           ///< s
  double vertical_offset = 0.0;  ///< m above the target
  double fx = 325.2;             ///< px, camera focal length (x)
  double cx = 323.1;             ///< px, principal point (x)
  int horizon = 10;              ///< N (the matrix has N + 1 rows)
  double dt = 0.2;               ///< s between nodes

  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
};

/// Fill `out` ((N+1)×13, resized once) with the reference. `pixel_x` NaN means "no pixel": line-of-sight yaw.
/// `a_dist_T` (m/s², T; finite, |a_z| < g) and `extra_height` (m) as above; zero leaves the seed's reference.
/// `yaw_offset` (rad, finite) is added to the yaw reference ψ̄ (e.g. to keep the direction of motion in view).
/// `goal_direction` (finite; zero: the line of sight) sets the goal's horizontal bearing from the target.
void make_reference(const Eigen::Vector3d& p_T, const Eigen::Vector4d& q_TB_wxyz, double pixel_x,
                    double t_since_start, const ReferenceSettings& s, RefMatrix& out,
                    const Eigen::Vector3d& a_dist_T = Eigen::Vector3d::Zero(), double extra_height = 0.0,
                    double yaw_offset = 0.0, const Eigen::Vector2d& goal_direction = Eigen::Vector2d::Zero());

/// Thin stateful wrapper: keeps the settings and the output buffer.
class ReferenceGenerator {
 public:
  explicit ReferenceGenerator(const ReferenceSettings& s);
  const RefMatrix& generate(const Eigen::Vector3d& p_T, const Eigen::Vector4d& q_TB_wxyz, double pixel_x,
                            double t_since_start, const Eigen::Vector3d& a_dist_T = Eigen::Vector3d::Zero(),
                            double extra_height = 0.0, double yaw_offset = 0.0,
                            const Eigen::Vector2d& goal_direction = Eigen::Vector2d::Zero());
  const ReferenceSettings& settings() const { return s_; }

 private:
  ReferenceSettings s_;
  RefMatrix out_;
};

}  // namespace control
}  // namespace nova
