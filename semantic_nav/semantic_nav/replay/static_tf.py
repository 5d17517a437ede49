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
        self._flipped: dict[tuple[str, str], bool] = {}
        self.skipped: list[str] = []
        """Transforms that could not be used (NaN, zero quaternion), with the reason."""

    def add_message(self, msg) -> None:
        """Add every transform of a ``tf2_msgs/TFMessage`` (rosbags or rclpy object); unusable
        ones are listed in :attr:`skipped`."""
        for t in msg.transforms:
            r, v = t.transform.rotation, t.transform.translation
            parent = t.header.frame_id.lstrip('/')
            child = t.child_frame_id.lstrip('/')
            try:
                pose = pose2d_from_position_quaternion(v.x, v.y, r.x, r.y, r.z, r.w)
            except ValueError as exc:
                self.skipped.append(f'{parent} -> {child} skipped: {exc}')
                continue
            # the child's z axis points down (a laser mounted upside down): R[2, 2] < 0
            norm = r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w
            flipped = 1.0 - 2.0 * (r.x * r.x + r.y * r.y) / norm < 0.0
            self._edges[(parent, child)] = pose
            self._edges[(child, parent)] = pose.inverse()
            self._flipped[(parent, child)] = self._flipped[(child, parent)] = flipped

    def __len__(self) -> int:
        return len(self._edges) // 2

    def lookup(self, parent: str, child: str) -> Pose2D | None:
        """Pose of ``child`` in ``parent`` (through intermediate frames), or None."""
        found = self._path(parent, child)
        return None if found is None else found[0]

    def upside_down(self, parent: str, child: str) -> bool:
        """Whether ``child``'s z axis points down in ``parent`` (an odd number of flips)."""
        found = self._path(parent, child)
        return bool(found is not None and found[1])

    def _path(self, parent: str, child: str) -> tuple[Pose2D, bool] | None:
        parent, child = parent.lstrip('/'), child.lstrip('/')
        if parent == child:
            return Pose2D(), False
        neighbours: dict[str, list[str]] = {}
        for a, b in self._edges:
            neighbours.setdefault(a, []).append(b)
        queue = deque([(parent, Pose2D(), False)])
        seen = {parent}
        while queue:
            frame, pose, flip = queue.popleft()
            for nxt in sorted(neighbours.get(frame, ())):
                if nxt in seen:
                    continue
                chained = pose.compose(self._edges[(frame, nxt)])
                chained_flip = flip != self._flipped[(frame, nxt)]
                if nxt == child:
                    return chained, chained_flip
                seen.add(nxt)
                queue.append((nxt, chained, chained_flip))
        return None
