# One room of the semantic map's room layer (semantic_nav.rooms; docs/rooms.md).

# Segmentation id (>= 1), stable as the map grows; the value of the room's cells in
# RoomArray.cells.
uint32 id
# "<class>_<n>" (office_3: the n-th room labelled office, in id order); "room_<id>" when
# unlabelled.
string name
# Most probable place class (one of RoomArray.classes); empty when unlabelled.
string label
# Probability of label in distribution; 0 when unlabelled.
float32 confidence
# Place-class distribution over RoomArray.classes; all zeros when unlabelled.
float32[] distribution
# Where the label comes from: "visits" (the filter's posteriors taken while the robot was inside
# the room), "cells" (the cell layer's labels of its cells) or "none".
string source
# Posteriors taken while the robot was inside the room.
uint32 visits
# "room", "corridor" or "hall".
string kind
# Area of its cells [m^2].
float64 area
# Mean position of its cells [m] in the header frame (may lie outside a non-convex room).
geometry_msgs/Point centroid
# Centre of its deepest cell [m]: where a goal "<name>" ends.
geometry_msgs/Point anchor
# Outer boundary of its cells [m] in the header frame.
geometry_msgs/Polygon outline
# Ids of its doors (RoomArray.door_ids).
uint32[] doors
