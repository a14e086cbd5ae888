#pragma once
/// @file
/// The simulated workcell and its scenarios as YAML (hw::sim::WorkcellConfig, hw::sim::Scenario).
///
/// Workcell (`config/workcells/paper.yaml`):
///
///     name: paper
///     robot: {urdf: ../robots/ur5.urdf}        # relative to the YAML file
///     seed: 0                                  # camera noise seeds derive from it
///     table: {min_xy: [x, y], max_xy: [x, y], height_m: 0.75}
///     floor: true
///     back_wall: {enabled: true, x_m: -1.6}
///     joint_history_s: 30
///     fixtures: [{name: bin, size_m: [x, y, z], pose: POSE}]
///     controller: {rate_hz, command_latency_s, watchdog_timeout_s, contact_distance_m,
///                  protective_stop_on_contact, q_initial_rad: [6 numbers]}
///     cameras:
///       - {id: 0, name: left, model: kinect_v2 | kinect_v1 | intel_f200, noise: true,
///          rate_hz: 15, phase_s: 0, pose: POSE}           # a fixed camera, or
///       - {id: 3, ..., mount: {link: wrist_camera_link, xyz: [..], rpy: [..]}}
///
/// POSE is `{xyz: [x, y, z], rpy: [roll, pitch, yaw]}` (URDF convention, radians) or
/// `{eye: [..], target: [..], up: [0, 0, 1]}` (an optical frame looking from eye at target,
/// hw::sim::lookAt). Scenario (`config/scenarios/danger_map_test.yaml`):
///
///     name: danger_map_test
///     workcell: ../workcells/paper.yaml        # relative to the YAML file
///     duration_s: 0                            # 0: the motion script's length
///     cameras: [0, 1, 2, 3]                    # active camera ids; absent: all
///     obstacles:
///       attached_boxes: [{name, link: tool0, size_m: [..], pose: {xyz, rpy}}]
///       static_boxes: [{name, size_m: [..], pose: POSE}]
///       humans:
///         - {name, forearm_radius_m, forearm_length_m, hand_radius_m, wrist_offset_m,
///            elbow_direction: [..], loop: false,
///            waypoints: [{t_s: 0, hand: [x, y, z]}, ...]}         # scripted, or
///         - {name, random_reach: {seed, rest: [..], target_min: [..], target_max: [..],
///                                 reach_s: [min, max], hold_s: [min, max],
///                                 pause_s: [min, max]}}
///     motion:
///       repetitions: 1
///       speed_fraction: 0.5
///       accel_fraction: 0.6
///       position_gain_per_s: 8
///       sample_period_s: 0.01
///       segments:
///         - hold: {duration_s: 1}
///         - joint: {q_rad: [6 numbers], duration_s: 2}
///         - cartesian: {pose: {xyz, rpy}, duration_s: 2}
///         - circle: {centre: [..], radius_m, normal: [0, 0, 1], period_s, turns: 1,
///                    start_angle_rad: 0, approach_s: 2, direction: 0}
///
/// Missing keys keep the defaults of the structs. An unknown or duplicated key, a value of
/// the wrong type, a sequence of the wrong length and a value out of range throw
/// dangermap::Error naming the key's full path (e.g. `motion.segments[2].circle.radius_m`)
/// and the offending value.

#include <string>

#include "dangermap/hw/sim/scenario.hpp"
#include "dangermap/hw/sim/workcell.hpp"

namespace dangermap::io {

/// Parses workcell YAML; a relative `robot.urdf` is resolved against `base_dir`. Validates
/// the result. Throws dangermap::Error as described in the file comment.
hw::sim::WorkcellConfig workcellConfigFromYaml(const std::string& yaml_text,
                                               const std::string& base_dir = ".");

/// Reads a workcell YAML file (relative paths inside resolved against its directory).
/// Throws dangermap::Error naming the file.
hw::sim::WorkcellConfig loadWorkcellConfig(const std::string& yaml_path);

/// Parses scenario YAML; a relative `workcell` path is resolved against `base_dir`.
/// Validates the result. Throws dangermap::Error as described in the file comment.
hw::sim::Scenario scenarioFromYaml(const std::string& yaml_text, const std::string& base_dir = ".");

/// Reads a scenario YAML file. Throws dangermap::Error naming the file.
hw::sim::Scenario loadScenario(const std::string& yaml_path);

}  // namespace dangermap::io
