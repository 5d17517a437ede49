"""Static transforms recorded on ``/tf_static`` (tf2 itself is not available as a wheel).

The replay uses them for one thing: the laser's mount on the robot (base frame -> laser
frame), which the mapper otherwise takes from ``config/mapping.yaml`` (``laser.mount``).
Only planar transforms are meaningful here; z, roll and pitch are dropped.
"""

from __future__ import annotations

from collections import deque

from semantic_nav.geometry import Pose2D, pose2d_from_position_quaternion


class StaticTransforms:
    """A tree of static transforms, parent -> child, looked up along its edges."""

    def __init__(self):
        self._edges: dict[tuple[str, str], Pose2D] = {}

    def add_message(self, msg) -> None:
        """Add every transform of a ``tf2_msgs/TFMessage`` (rosbags or rclpy object)."""
        for t in msg.transforms:
            r, v = t.transform.rotation, t.transform.translation
            pose = pose2d_from_position_quaternion(v.x, v.y, r.x, r.y, r.z, r.w)
            parent = t.header.frame_id.lstrip('/')
            child = t.child_frame_id.lstrip('/')
            self._edges[(parent, child)] = pose
            self._edges[(child, parent)] = pose.inverse()

    def __len__(self) -> int:
        return len(self._edges) // 2

    def lookup(self, parent: str, child: str) -> Pose2D | None:
        """Pose of ``child`` in ``parent`` (through intermediate frames), or None."""
        parent, child = parent.lstrip('/'), child.lstrip('/')
        if parent == child:
            return Pose2D()
        neighbours: dict[str, list[str]] = {}
        for a, b in self._edges:
            neighbours.setdefault(a, []).append(b)
        queue = deque([(parent, Pose2D())])
        seen = {parent}
        while queue:
            frame, pose = queue.popleft()
            for nxt in sorted(neighbours.get(frame, ())):
                if nxt in seen:
                    continue
                chained = pose.compose(self._edges[(frame, nxt)])
                if nxt == child:
                    return chained
                seen.add(nxt)
                queue.append((nxt, chained))
        return None
