# The paper's danger-map construction test (Section IV-B): a 10 cm x 20 cm object on the end
# effector, three near-circular end-effector paths about the base axis of radius 0.20, 0.32
# and 0.46 m taking 9.1, 14.69 and 21.06 s, one after another, 20 times. Each circle starts
# with a 0.5 s move out (or in) to its start on the +x axis, so a repetition takes 46.35 s.
# Set motion.repetitions (or Scenario::motion.repetitions after loading) to shorten the run;
# duration_s 0 follows it. Schema: io/scenario_yaml.hpp.
name: danger_map_test
workcell: ../workcells/paper.yaml
duration_s: 0
cameras: [0, 1, 2, 3]
obstacles:
  attached_boxes:
    # 10 x 20 cm across the tool axis, 10 cm along it, starting 1 cm beyond the flange.
    - name: carried_object
      link: tool0
      size_m: [0.10, 0.20, 0.10]
      pose: {xyz: [0.0, 0.0, 0.06], rpy: [0.0, 0.0, 0.0]}
motion:
  repetitions: 20
  speed_fraction: 0.5
  accel_fraction: 0.6
  segments:
    - circle: {centre: [0.0, 0.0, 0.45], radius_m: 0.20, period_s: 9.1, approach_s: 0.5}
    - circle: {centre: [0.0, 0.0, 0.45], radius_m: 0.32, period_s: 14.69, approach_s: 0.5}
    - circle: {centre: [0.0, 0.0, 0.45], radius_m: 0.46, period_s: 21.06, approach_s: 0.5}
