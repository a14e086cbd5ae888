// Integrates one synthetic frame through an installed dangermap and checks the result.
#include <dangermap/engine/integrator.hpp>
#include <iostream>

int main() {
  dangermap::engine::IntegratorConfig config;
  config.preprocess.downsample = false;
  config.preprocess.outlier_stage = dangermap::engine::OutlierStage::kOff;
  dangermap::engine::Integrator integrator(config);
  dangermap::kernels::Frame frame;
  frame.stamp_s = 1.0;
  frame.T_base_cam.translation() = Eigen::Vector3d(1.0, 0.0, 1.0);
  for (int i = 0; i < 100; ++i) frame.points.push_back(-0.5f, 0.01f * i, -0.8f);
  const auto stats = integrator.integrate(frame);
  const auto costed = integrator.map().costedCount();
  std::cout << "status " << dangermap::engine::toString(stats.status) << ", " << costed
            << " costed voxels\n";
  return stats.status == dangermap::engine::FrameStatus::kIntegrated && costed > 0 ? 0 : 1;
}
