# The simulated office floor of `make demo` (semantic_nav.demo_world).
#
# Everything is seeded: the same file and seed give the same bag, byte for byte.
# The place classifier is SIMULATED (no camera, no CNN): it emits per-frame likelihoods with
# the error structure of the paper's Table I; see semantic_nav/demo_world/place_classifier.py.
version: 1
seed: 7
duration: 600.0            # [s] of driving (the route repeats laps until then)
start_time: "2026-03-02T09:00:00+10:00"   # first stamp (a Monday morning in Brisbane)
domain: office             # label set of config/places.yaml the classifier reports
resolution: 0.05           # [m/cell] of the ground-truth floor plan

drive:
  speed: 0.5               # [m/s]
  turn_rate: 0.8           # [rad/s]
  odom_rate: 20.0          # [Hz] odometry and /tf messages
  odom_scale_error: 0.01   # systematic distance error (wheel radius)
  odom_heading_bias: 0.001 # [rad/m] systematic heading drift
  odom_noise_distance: 0.01  # [m/sqrt(m)]
  odom_noise_heading: 0.003  # [rad/sqrt(m + rad)]

laser:
  beams: 360
  angle_min: -3.141592653589793
  angle_increment: 0.017453292519943295   # 1 degree
  range_min: 0.05
  range_max: 12.0
  noise: 0.01              # [m] standard deviation
  dropout: 0.002           # fraction of NaN readings
  rate: 10.0               # [Hz]

classifier:
  rate: 5.0                # [Hz] camera frames
  offset: 0.05             # [s] camera clock offset from the laser (not synchronised)
  episode_frames: 4.0      # mean length of an error episode [frames]
  margin: [2.0, 4.0]       # logit advantage of the reported class on a correct frame
  error_margin: [0.8, 2.5] # ... on a wrong frame (a CNN is less sure when it is wrong)
  hfov_deg: 60.0           # camera field of view: the true label is the place it sees
  view_range: 5.0          # [m] how far the camera's view counts
  noise: 0.6               # logit noise of the other classes
  second_guess: 1.2        # logit bonus of the true class when wrong
  accuracy:                # designed top-1 accuracy per class (Table I: 100 % corridor .. 49 % lobby)
    corridor: 0.95
    office: 0.88
    kitchen: 0.72
    conference_room: 0.65
    lobby: 0.55
  confusion:               # where each class's errors go
    office: {conference_room: 0.5, corridor: 0.3, kitchen: 0.2}
    corridor: {lobby: 0.5, office: 0.4, conference_room: 0.1}
    kitchen: {office: 0.5, lobby: 0.3, conference_room: 0.2}
    conference_room: {office: 0.7, lobby: 0.2, kitchen: 0.1}
    lobby: {corridor: 0.6, office: 0.2, conference_room: 0.2}

topics:
  scan: /scan
  odom: /odom
  posterior: /place_posterior
  clock: /clock
  tf: /tf
  tf_static: /tf_static
  ground_truth_pose: /ground_truth/pose

frames:
  odom: odom
  base: base_link
  laser: laser
  camera: camera
  world: world
