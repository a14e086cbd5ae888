# The paper's workcell (Fig. 2): a UR5 on a table, two Kinect V2 at +-45 degrees facing the
# robot, a Kinect V1 overhead and an Intel F200 on the end effector. The fixed cameras are
# hw::sim::paperRig's poses; the F200 rides on the URDF's wrist_camera_link (its optical
# frame). Base frame: origin at the robot base on the table top, z up, x towards the person
# in front of the table; metres, radians, seconds. Schema: io/scenario_yaml.hpp.
name: paper
robot:
  urdf: ../robots/ur5.urdf
seed: 0                      # camera noise seeds derive from it and the camera id
table:                       # table top at z = 0 (hw::sim::DefaultScene's)
  min_xy: [-0.4, -0.8]
  max_xy: [1.2, 0.8]
  height_m: 0.75             # the floor is this far below the table top
floor: true
back_wall:
  enabled: true
  x_m: -1.6
joint_history_s: 30          # joint states kept for posing frames and the self-filter
fixtures: []                 # an empty table: the danger-map test sees only the arm's load
controller:
  rate_hz: 500               # 500 (e-Series) or 125 (CB3)
  command_latency_s: 0.004
  watchdog_timeout_s: 0.1
  q_initial_rad: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966,
                  -1.5707963267948966, 0.0]
cameras:
  # 2.2 m out horizontally at azimuth +45 / -45 degrees, 1.2 m above the table.
  - id: 0
    name: kinect_v2_left
    model: kinect_v2
    phase_s: 0.0
    pose: {eye: [1.5556349186104046, 1.5556349186104046, 1.2], target: [0.3, 0.0, 0.3]}
  - id: 1
    name: kinect_v2_right
    model: kinect_v2
    phase_s: 0.022222222222222223          # 1/45 s
    pose: {eye: [1.5556349186104046, -1.5556349186104046, 1.2], target: [0.3, 0.0, 0.3]}
  - id: 2
    name: kinect_v1_overhead
    model: kinect_v1
    phase_s: 0.044444444444444446          # 2/45 s
    pose: {eye: [0.3, 0.0, 2.2], target: [0.3, 0.0, 0.0], up: [1.0, 0.0, 0.0]}
  - id: 3
    name: f200_wrist
    model: intel_f200
    phase_s: 0.008333333333333333          # 1/120 s
    mount: {link: wrist_camera_link, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
