#include "dangermap/engine/config.hpp"

#include <cmath>

#include "dangermap/error.hpp"

namespace dangermap::engine {

void MapConfig::validate() const {
  if (!(resolution_m > 0.0 && resolution_m <= 10.0)) {
    throw makeError("MapConfig: resolution_m must be in (0, 10], got ", resolution_m);
  }
  if (!(alpha > 0.0f && std::isfinite(alpha))) {
    throw makeError("MapConfig: alpha must be > 0, got ", alpha);
  }
  if (!(occupied_cost > 0.0f && occupied_cost < 1.0f)) {
    throw makeError("MapConfig: occupied_cost must be in (0, 1), got ", occupied_cost);
  }
  if (!(cost_floor >= 0.0f && cost_floor < occupied_cost)) {
    throw makeError("MapConfig: cost_floor must be in [0, occupied_cost), got ", cost_floor);
  }
  if (!(hold_gap_s > 0.0)) throw makeError("MapConfig: hold_gap_s must be > 0, got ", hold_gap_s);
  if (!(occupied_now_window_s >= 0.0)) {
    throw makeError("MapConfig: occupied_now_window_s must be >= 0, got ", occupied_now_window_s);
  }
}

void PreprocessConfig::validate() const {
  if (!(flying_pixel_min_jump_m > 0.0f) || !std::isfinite(flying_pixel_min_jump_m) ||
      !(flying_pixel_relative_jump >= 0.0f) || !std::isfinite(flying_pixel_relative_jump)) {
    throw makeError(
        "PreprocessConfig: need flying_pixel_min_jump_m > 0 and "
        "flying_pixel_relative_jump >= 0, got ",
        flying_pixel_min_jump_m, " and ", flying_pixel_relative_jump);
  }
  if (!std::isfinite(crop.radius_m)) {
    throw makeError("PreprocessConfig: crop radius must be finite, got ", crop.radius_m);
  }
  if (crop.use_box && !(crop.box_min.array() <= crop.box_max.array()).all()) {
    throw makeError("PreprocessConfig: crop box min [", crop.box_min.transpose(), "] exceeds max [",
                    crop.box_max.transpose(), "]");
  }
  if (!(crop.min_range_m >= 0.0f && crop.min_range_m <= crop.max_range_m)) {
    throw makeError("PreprocessConfig: need 0 <= min_range_m <= max_range_m, got ",
                    crop.min_range_m, " and ", crop.max_range_m);
  }
  if (downsample && !(downsample_leaf_m > 0.0f)) {
    throw makeError("PreprocessConfig: downsample_leaf_m must be > 0, got ", downsample_leaf_m);
  }
  if (outlier_stage != OutlierStage::kOff) {
    if (outliers.mean_k < 1) {
      throw makeError("PreprocessConfig: outliers.mean_k must be >= 1, got ", outliers.mean_k);
    }
    if (!std::isfinite(outliers.stddev_mul)) {
      throw makeError("PreprocessConfig: outliers.stddev_mul must be finite, got ",
                      outliers.stddev_mul);
    }
  }
  if (outlier_stage == OutlierStage::kAfterDownsample && !downsample) {
    throw Error("PreprocessConfig: outlier_stage after_downsample needs downsample on");
  }
}

void IntegratorConfig::validate() const {
  map.validate();
  preprocess.validate();
  if (num_threads < 0)
    throw makeError("IntegratorConfig: num_threads must be >= 0, got ", num_threads);
  if (max_cameras < 1 || max_cameras > 16) {
    throw makeError("IntegratorConfig: max_cameras must be in [1, 16], got ", max_cameras);
  }
  if (std::isnan(max_range_m)) throw Error("IntegratorConfig: max_range_m is NaN");
  if (!(self_filter_tolerance_m >= 0.0) || !std::isfinite(self_filter_tolerance_m)) {
    throw makeError("IntegratorConfig: self_filter_tolerance_m must be finite and >= 0, got ",
                    self_filter_tolerance_m);
  }
}

SelfFilterMode parseSelfFilterMode(const std::string& name) {
  if (name == "capsules") return SelfFilterMode::kCapsules;
  if (name == "ray_mask") return SelfFilterMode::kRayMask;
  throw makeError("unknown self-filter mode '", name, "' (capsules, ray_mask)");
}

const char* toString(SelfFilterMode mode) {
  switch (mode) {
    case SelfFilterMode::kCapsules:
      return "capsules";
    case SelfFilterMode::kRayMask:
      return "ray_mask";
  }
  return "?";
}

FreeSpaceBackend parseBackend(const std::string& name) {
  if (name == "auto") return FreeSpaceBackend::kAuto;
  if (name == "dda") return FreeSpaceBackend::kDda;
  if (name == "embree") return FreeSpaceBackend::kEmbree;
  if (name == "projective") return FreeSpaceBackend::kProjective;
  throw makeError("unknown free-space backend '", name, "' (auto, dda, embree, projective)");
}

RayMode parseRayMode(const std::string& name) {
  if (name == "exact") return RayMode::kExact;
  if (name == "discretized") return RayMode::kDiscretized;
  throw makeError("unknown ray mode '", name, "' (exact, discretized)");
}

OutlierStage parseOutlierStage(const std::string& name) {
  if (name == "off") return OutlierStage::kOff;
  if (name == "before_downsample") return OutlierStage::kBeforeDownsample;
  if (name == "after_downsample") return OutlierStage::kAfterDownsample;
  throw makeError("unknown outlier stage '", name, "' (off, before_downsample, after_downsample)");
}

const char* toString(FreeSpaceBackend b) {
  switch (b) {
    case FreeSpaceBackend::kAuto:
      return "auto";
    case FreeSpaceBackend::kDda:
      return "dda";
    case FreeSpaceBackend::kEmbree:
      return "embree";
    case FreeSpaceBackend::kProjective:
      return "projective";
  }
  return "?";
}

const char* toString(RayMode m) { return m == RayMode::kExact ? "exact" : "discretized"; }

const char* toString(OutlierStage s) {
  switch (s) {
    case OutlierStage::kOff:
      return "off";
    case OutlierStage::kBeforeDownsample:
      return "before_downsample";
    case OutlierStage::kAfterDownsample:
      return "after_downsample";
  }
  return "?";
}

}  // namespace dangermap::engine
