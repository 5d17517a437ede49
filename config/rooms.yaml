# Rooms configuration (semantic_nav.rooms): segmentation of the occupancy map into rooms and doors.
#
# Read once by semantic_nav.rooms.load_room_config into a frozen RoomConfig; unknown keys are
# errors. Units: metres, square metres. docs/rooms.md ("Segmentation") explains the method.
version: 1

segmentation:
  max_door_width: 1.6          # [m] widest passage that can separate two rooms; wider
                               # openings never split (an open-plan area stays one room)
  min_width_ratio: 1.5         # a part behind a passage is a room only if its widest free
                               # width is >= this x the passage's width
  min_core_area: 0.5           # [m2] ... and it keeps this much area when eroded to the
                               # passage's half-width (alcoves, furniture gaps are not rooms)
  large_core_area: 4.0         # [m2] a part that keeps this much area at that erosion (a long
  large_width_ratio: 1.2       # corridor behind a door, a hall) needs only this ratio
  min_door_width: 0.4          # [m] a shorter border between two rooms (a corner, a gap in a
                               # wall) is not a door
  max_opening_width: 2.2       # [m] openings in straight thin walls up to this wide are closed
                               # along the wall's line before segmenting (0: off) ...
  opening_jamb: 0.25           # [m] ... where a wall ends in line with the opening for this long
  opening_max_wall: 0.3        # [m] ... and is at most this thick there
  hall_split_width: 3.0        # [m] a corridor narrower than this opening without a door onto a
                               # part of its segment this wide and of hall_min_area (a hall) is
                               # split off it (0: off) ...
  min_corridor_area: 5.0       # [m2] ... if elongated (corridor_min_elongation) and this large
  min_room_area: 1.0           # [m2] smaller segments merge into their longest-border neighbour
  max_clutter_area: 1.0        # [m2] free-standing obstacles up to this size (furniture, pillars,
                               # laser speckle) are seen through: they never separate rooms
  clutter_max_length: 0.6      # [m] ... if no longer than this (any shape)
  clutter_min_thickness: 0.45  # [m] ... or at least this thick (long thin ones are walls)
  attach_distance: 0.5         # [m] isolated free specks this close to a room join it (else 0)
  corridor_min_elongation: 3.0 # area / width^2 of a corridor at least this ...
  corridor_max_width: 3.0      # [m] ... and its widest free width at most this
  hall_min_area: 80.0          # [m2] a room (not a corridor) this large is a hall
  min_id_overlap: 0.3          # a room keeps a previous id when they share this fraction of
                               # the smaller of the two
  max_cells: 40000000          # refuse larger grids (as the mapper's grid.max_cells)
  max_work_cells: 4000000      # a bigger map (bounding box of its free cells) is segmented on
                               # coarser cells, then refined at full resolution

# Room labels (semantic_nav.rooms.labels; docs/rooms.md, "Room labels"): a room is labelled from
# the place posteriors taken while the robot was inside it, else from its cells' labels, else
# not at all.
labels:
  door_margin: 0.6             # [m] a posterior taken closer than this to the room's border
                               # weighs less (linearly; the filter lags behind a door)
  min_visit_weight: 3.0        # summed weight of the posteriors a room needs to be labelled
                               # from them (else from its cells)
  min_labelled_fraction: 0.2   # share of its cells the cell layer must label for that
