# dangermap's default configuration: every field of engine::IntegratorConfig with its
# default, which follows the paper's Table I. Load with io::loadIntegratorConfig; regenerate
# with io::integratorConfigToYaml(engine::IntegratorConfig{}) when a default changes (the
# io tests check that this file equals the defaults and lists every field).
# Every key is optional; a missing key keeps its default, an unknown key is an error.
map:
  resolution_m: 0.05                 # voxel edge, m (Table I: 5 cm)
  alpha: 0.3                         # Eq. 1 decay rate alpha, 1/s (Table I)
  occupied_cost: 0.999               # cost of a voxel seen occupied, (0, 1)
  cost_floor: 0.01                   # decayed cost below this becomes 0
  hold_gap_s: 1.0                    # one update decays by at most this long, s
  decay_unobserved: false            # also decay voxels no ray observed
  occupied_now_window_s: 0.25        # occupied voxels count as "now" this long, s
preprocess:
  crop:
    center: [0.0, 0.0, 0.0]          # sphere centre [x, y, z], m, base frame
    radius_m: 1.5                    # keep points this close to the centre; <= 0 off
    use_box: false                   # also keep only points inside the box
    box_min: [-1.5, -1.5, -1.5]      # box corner [x, y, z], m, base frame
    box_max: [1.5, 1.5, 1.5]         # box corner [x, y, z], m, base frame
    min_range_m: 0.0                 # nearest valid distance from the sensor
    max_range_m: 1e+09               # farthest valid distance from the sensor
  downsample: true                   # voxel-grid downsample to leaf centroids
  downsample_leaf_m: 0.05            # leaf edge, m
  outlier_stage: after_downsample    # off | before_downsample | after_downsample
  outliers:
    mean_k: 8                        # neighbours per point, >= 1
    stddev_mul: 3.0                  # threshold: mean + stddev_mul * sigma
  cropped_points_clear_space: true   # rays to cropped points still clear free space
  flying_pixel_filter: true          # organised frames: drop mixed-depth (flying) pixels at edges
  flying_pixel_filter_all_sensors: false # also structured-light and stereo frames (else ToF and unknown)
  flying_pixel_min_jump_m: 0.04      # flying pixels: least depth jump to a neighbour, m
  flying_pixel_relative_jump: 0.02   # or this fraction of the depth if larger
integrator:
  ray_mode: discretized              # exact | discretized
  backend: auto                      # auto | dda | embree | projective
  max_range_m: -1.0                  # longer rays are cut, no endpoint; < 0 off
  num_threads: 0                     # TBB arena size; 0 = all cores
  split_single_frames: true          # a frame on its own over the threads (false: on one)
  max_cameras: 16                    # camera ids in [0, max_cameras), <= 16
  self_filter: capsules              # capsules | ray_mask (robot points: inside a link, or on a ray that meets one)
  self_filter_tolerance_m: 0.02      # ray_mask: how far behind the body a point may lie
