# The room layer of a semantic map: rooms with names, labels and confidence, the doors between
# them and the room id of every cell (semantic_mapper's semantic_map/rooms; docs/rooms.md).

# Stamp of the map the rooms were segmented from; its frame (map).
std_msgs/Header header
# Place classes of the map's layers, in the order of Room.distribution.
string[] classes
Room[] rooms

# Doors, as parallel arrays (door k: door_ids[k], ...).
uint32[] door_ids
# The two rooms door k joins: door_rooms[2k] and door_rooms[2k + 1].
uint32[] door_rooms
# Its cut line [m], from door_endpoints[2k] to door_endpoints[2k + 1].
geometry_msgs/Point[] door_endpoints
# Length of its cut line [m].
float32[] door_widths

# The grid of the room ids (as the map's OccupancyGrid.info) and the room id of each cell,
# row-major from the origin cell; 0 = no room.
nav_msgs/MapMetaData info
uint32[] cells
