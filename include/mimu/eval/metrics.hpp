// Error figures against a reference orientation.
//
// BROAD (Laidig et al. 2021): q_err = q_est (x) conj(q_ref), an error in the
// earth frame; total = 2 acos|w|, heading = 2 atan|z / w|, inclination =
// 2 acos sqrt(w^2 + z^2); RMS in degrees over `movement` samples whose
// reference is not NaN.
//
// Paper, Table 2: ZXY Euler-angle errors (yaw, pitch, roll), the band +-X that
// holds 95 % of the samples, split into rest, slow and fast movement by the
// angular rate (thresholds in Table2Options).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace mimu::eval {

struct ErrorAngles {
  double total_deg = 0;
  double heading_deg = 0;
  double inclination_deg = 0;
};

/// BROAD's per-sample error angles between an estimate and a reference.
ErrorAngles error_angles(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_ref);

struct BroadErrors {
  double total_rmse_deg = 0;
  double heading_rmse_deg = 0;
  double inclination_rmse_deg = 0;
  std::size_t samples = 0;  // samples that counted
};

/// RMS figures over the samples with movement != 0 (all samples if movement
/// is empty) and a finite reference. Throws std::invalid_argument when the
/// lengths differ or no sample counts.
BroadErrors broad_errors(const std::vector<Eigen::Vector4d>& q_est,
                         const std::vector<Eigen::Vector4d>& q_ref,
                         const std::vector<std::uint8_t>& movement);

struct Table2Options {
  double rest_below_dps = 5.0;   // |omega| below: at rest
  double fast_above_dps = 60.0;  // |omega| above: fast; between: slow
  double smoothing_s = 0.25;     // centred moving average of |omega| before splitting
  double coverage = 0.95;        // fraction of samples the band holds
};

struct Band {
  double yaw_deg = 0, pitch_deg = 0, roll_deg = 0;
  std::size_t samples = 0;
};

struct Table2 {
  Band rest, slow, fast;
};

/// The paper's Table 2 from estimates, reference and the gyro rates (rad/s),
/// over samples with a finite reference.
Table2 table2_bands(const std::vector<Eigen::Vector4d>& q_est,
                    const std::vector<Eigen::Vector4d>& q_ref,
                    const std::vector<Eigen::Vector3d>& gyr, double sampling_rate_hz,
                    const Table2Options& opt = {});

}  // namespace mimu::eval
