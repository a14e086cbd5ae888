#pragma once
/// @file
/// The integrator configuration as YAML. The schema mirrors engine::IntegratorConfig:
///
///     map:        {resolution_m, alpha, occupied_cost, cost_floor, hold_gap_s,
///                  decay_unobserved, occupied_now_window_s}
///     preprocess: {crop: {center, radius_m, use_box, box_min, box_max, min_range_m,
///                         max_range_m},
///                  downsample, downsample_leaf_m, outlier_stage,
///                  outliers: {mean_k, stddev_mul}, cropped_points_clear_space}
///     integrator: {ray_mode, backend, max_range_m, num_threads, max_cameras}
///
/// Vectors are three-element sequences `[x, y, z]` (metres, base frame). Enums take the
/// names engine::parseRayMode, parseBackend and parseOutlierStage accept. A missing key
/// keeps its default; an unknown or duplicated key, a value of the wrong type and a value
/// engine::IntegratorConfig::validate() rejects all throw dangermap::Error with the key's
/// full path (e.g. `preprocess.crop.radius_m`) and the offending value. The repository's
/// documented default file is `config/dangermap.yaml`.

#include <string>

#include "dangermap/engine/config.hpp"

namespace dangermap::io {

/// Parses YAML text into an IntegratorConfig (defaults for missing keys) and validates
/// it. Empty text gives the defaults. Throws dangermap::Error as described in the file
/// comment, and for text that is not YAML (with line and column).
engine::IntegratorConfig integratorConfigFromYaml(const std::string& yaml_text);

/// Reads the YAML file `yaml_path` with integratorConfigFromYaml. Throws dangermap::Error
/// naming the file when it cannot be read or its contents are rejected.
engine::IntegratorConfig loadIntegratorConfig(const std::string& yaml_path);

/// Writes every field of `config` as YAML in the schema above, one commented line per
/// field, with floating-point values in their shortest exact form, so that
/// integratorConfigFromYaml(integratorConfigToYaml(c)) equals c field by field. Does not
/// validate.
std::string integratorConfigToYaml(const engine::IntegratorConfig& config);

}  // namespace dangermap::io
