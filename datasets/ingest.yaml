# vrdemo ingest config (vrdemo ingest --config datasets/ingest.yaml). Every value here is the default;
# docs/ingest.md explains each. Copy it, change the mapping or add per-operator calibration
# (retarget.calibration: {index_mcp: [0.1, 1.2], ...}), and pass it.
retarget:
  # auto: a header's retarget_method; else joint_angles for vrdemo synth's logs (the shipped samples), anatomical for the rest
  method: auto
  mapping:
  - robot: f1_spread
    feature: spread
    human: [0.0, 0.9]
    robot_range: null
  - robot: f2_spread
    feature: spread
    human: [0.0, 0.9]
    robot_range: null
  - robot: f1_prox
    feature: index_mcp
    human: [0.0, 1.4]
    robot_range: null
  - robot: f2_prox
    feature: middle_mcp
    human: [0.0, 1.4]
    robot_range: null
  - robot: f3_prox
    feature: thumb_mcp
    human: [0.0, 0.9]
    robot_range: null
  - robot: f1_dist
    feature: index_curl
    human: [0.0, 2.0]
    robot_range: null
  - robot: f2_dist
    feature: middle_curl
    human: [0.0, 2.0]
    robot_range: null
  - robot: f3_dist
    feature: thumb_ip
    human: [0.0, 1.1]
    robot_range: null
  anatomical:
  - robot: f1_spread
    feature: spread
    human: [0.3, 0.9]
    robot_range: null
  - robot: f2_spread
    feature: spread
    human: [0.3, 0.9]
    robot_range: null
  - robot: f1_prox
    feature: index_closure
    human: [0.6, 3.4]
    robot_range: null
  - robot: f2_prox
    feature: middle_closure
    human: [0.6, 3.4]
    robot_range: null
  - robot: f3_prox
    feature: thumb_opposition
    human: [0.0, 0.35]
    robot_range: null
  - robot: f1_dist
    feature: index_curl
    human: [0.2, 2.0]
    robot_range: null
  - robot: f2_dist
    feature: middle_curl
    human: [0.2, 2.0]
    robot_range: null
  - robot: f3_dist
    feature: thumb_curl
    human: [0.3, 1.6]
    robot_range: null
  joint_rotations:
  - robot: f1_spread
    feature: spread_rot
    human: [0.0, 0.9]
    robot_range: null
  - robot: f2_spread
    feature: spread_rot
    human: [0.0, 0.9]
    robot_range: null
  - robot: f1_prox
    feature: index_mcp_rot
    human: [0.0, 1.4]
    robot_range: null
  - robot: f2_prox
    feature: middle_mcp_rot
    human: [0.0, 1.4]
    robot_range: null
  - robot: f3_prox
    feature: thumb_mcp_rot
    human: [0.0, 0.9]
    robot_range: null
  - robot: f1_dist
    feature: index_curl_rot
    human: [0.0, 2.0]
    robot_range: null
  - robot: f2_dist
    feature: middle_curl_rot
    human: [0.0, 2.0]
    robot_range: null
  - robot: f3_dist
    feature: thumb_ip_rot
    human: [0.0, 1.1]
    robot_range: null
  calibration: {}
  smoothing: 0.7
controller: {scale: 1.0, heading: 0.0, stick_dead_zone: 0.5, grasp_button: primary}
clock_jump: 0.5
# MuJoCo cameras rendered at every frame into video features observation.images.<name>
# (vrdemo ingest --cameras front,side); none by default, and then nothing is rendered
cameras: {names: [], width: 128, height: 128, shadows: false}
