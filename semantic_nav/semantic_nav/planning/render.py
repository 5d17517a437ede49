"""PNG of a semantic map with planned paths, in the manner of the paper's Fig. 7.

One panel per plan, stacked top to bottom (the paper shows working hours above night), each
titled with its time, profile, cost and length; the label map underneath uses the classes'
colours (black = occupied, white = never observed, grey = free without a label). With a room
layer (``rooms=``) the map underneath is the room layer's instead (every room in its label's
colour, doors as red lines), the layer the plans were costed on. Written
atomically with matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence

import numpy as np

from semantic_nav.planning.planner import Plan
from semantic_nav.semantic_map import SemanticMap
from semantic_perception.common.atomic import atomic_write_bytes

_PATH_COLOURS = ('#d62728', '#1f77b4', '#9467bd', '#17becf', '#e377c2', '#8c564b')


def plan_title(plan: Plan) -> str:
    when = plan.when.strftime('%a %Y-%m-%d %H:%M %Z') if plan.when is not None else 'no time'
    return (f'{when}: profile {plan.profile}, cost {plan.cost:.1f}, '
            f'length {plan.length:.1f} m')


def render_plans_png(smap: SemanticMap, plans: Sequence[Plan], path: str | os.PathLike,
                     *, titles: Sequence[str] | None = None, dpi: int = 120,
                     rooms=None) -> None:
    """Write a PNG of ``smap`` with one panel per plan (see module doc); ``rooms``: its
    :class:`~semantic_nav.rooms.layer.RoomLayer` to draw instead of the cell labels."""
    from matplotlib.figure import Figure  # Agg canvas; pyplot's global state is not used
    from matplotlib.patches import Patch

    g = smap.geometry
    extent = (g.origin_x, g.origin_x + g.width * g.resolution,
              g.origin_y, g.origin_y + g.height * g.resolution)
    from semantic_nav.rooms.render import indexed_image, room_image

    if rooms is not None:
        image = np.flipud(room_image(smap, rooms))
    else:
        image = np.flipud(smap.label_image())  # row 0 is the origin (bottom)
    picture = indexed_image(image)  # indexed once, drawn on every panel
    panels = max(1, len(plans))
    aspect = g.height / max(g.width, 1)
    width_in = 8.0
    panel_in = (width_in - 1.0) * aspect + 0.9  # axes at equal aspect + title and labels
    legend_in = 0.6
    fig = Figure(figsize=(width_in, min(60.0, panels * panel_in + legend_in)))
    axes = fig.subplots(panels, 1, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        ax.imshow(**picture, extent=extent)
        for door in rooms.doors if rooms is not None else ():
            (x0, y0), (x1, y1) = door.endpoints
            ax.plot([x0, x1], [y0, y1], '-', color='#d62728', lw=1.0)
        ax.set_xlabel(f'x [m] ({g.frame_id})')
        ax.set_ylabel('y [m]')
        if i >= len(plans):
            continue
        plan = plans[i]
        colour = _PATH_COLOURS[i % len(_PATH_COLOURS)]
        ax.plot(plan.points[:, 0], plan.points[:, 1], '-', color=colour, lw=2.2)
        ax.plot(*plan.points[0], 'o', ms=8, mfc='white', mec='black', label='start')
        ax.plot(*plan.points[-1], '*', ms=14, mfc=colour, mec='black', label='goal')
        ax.set_title(titles[i] if titles is not None else plan_title(plan), fontsize=9)
    handles = [Patch(facecolor=np.asarray(c) / 255.0, edgecolor='black', label=name)
               for name, c in zip(smap.labels.display_names, smap.labels.colours)]
    handles += [Patch(facecolor=np.asarray(smap.labels.unknown_colour) / 255.0,
                      edgecolor='black', label='no label' if rooms is None else
                      'free, in no room'),
                Patch(facecolor='black', label='occupied')]
    fig.legend(handles=handles, loc='lower center', ncol=min(len(handles), 4), fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, legend_in / (panels * panel_in + legend_in), 1, 1))
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=dpi, metadata={'Software': None})
    atomic_write_bytes(path, buffer.getvalue())
