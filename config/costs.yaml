# Traversal costs of place labels for the semantic planner, and when each set applies.
#
# A step of length l [m] between two cells costs l × the mean of the two cells' cost factors,
# so a factor of 3 makes a metre through that place count like three metres of corridor. The
# planner finds the path of least total cost (optimal 8-connected A*). Factors are numbers
# >= 1 or the word `lethal` (never enter). See docs/planner.md.
version: 1
# The label set (config/places.yaml) these profiles refer to; profile labels are checked
# against its classes.
domain: office

# Radius [m] of the robot's inscribed circle: cells whose centre is closer than this to an
# occupied cell are lethal.
robot_radius: 0.25
# Between robot_radius and radius [m] from an obstacle a penalty
#   max_penalty * exp(-cost_scaling_factor * (d - robot_radius))
# is added to a cell's factor (the fall-off band of Nav2's inflation layer).
inflation:
  radius: 0.75
  cost_scaling_factor: 5.0
  max_penalty: 3.0

# The keepout mask semantic_keepout/mask (nav_msgs/OccupancyGrid, a Nav2 costmap filter mask):
# factor 1 -> 0, lethal -> 100, factors above 1 -> 1..99 linearly up to max_factor (99).
costmap:
  max_factor: 25.0

# A goal by label ("kitchen": the nearest one) goes only to connected areas of that label of
# at least this size [m²]; a few misclassified cells are not a kitchen.
#
# On a map with a room layer (docs/rooms.md), a goal by room name ("office_3") or by label
# ("kitchen": the room labelled kitchen that is cheapest to reach) ends at the room's target:
# `centre` (its deepest cell) or `door` (inside the room, next to its cheapest door).
goals:
  min_area: 2.0
  room_target: centre

profiles:
  working_hours:
    description: People work in their offices; take the corridors instead.
    labels:
      office: 25.0
      conference_room: 10.0
      kitchen: 2.0
      lobby: 1.0
      corridor: 1.0
    other_labels: 1.0     # classes of the map not listed above
    unlabelled: 1.5       # free cells no class is confident about
    unknown: lethal       # cells never observed
    by_room: true         # on a map with rooms, a whole office costs the office factor
  lunch:
    description: Working hours, and the kitchen is busy.
    labels:
      office: 25.0
      conference_room: 10.0
      kitchen: 15.0
      lobby: 2.0
      corridor: 1.0
    unlabelled: 1.5
    unknown: lethal
    by_room: true
  night:
    description: Nobody is disturbed; the shortest path is best.
    labels: {}
    unlabelled: 1.0
    unknown: lethal

schedule:
  # IANA time zone of the windows below (the paper's robot ran in Brisbane, which has no
  # daylight-saving time). Set your own, e.g. Europe/Berlin.
  time_zone: Australia/Brisbane
  # Profile when no rule matches.
  default: night
  # First matching rule wins. `days` are the days a window starts (mon..sun, weekdays,
  # weekend, daily); times are local, quoted 'HH:MM'. A window whose end is not after its
  # start crosses midnight ('22:00' to '02:00' runs into the next day).
  rules:
    - days: weekdays
      start: '12:00'
      end: '13:30'
      profile: lunch
    - days: weekdays
      start: '07:00'
      end: '19:00'
      profile: working_hours
