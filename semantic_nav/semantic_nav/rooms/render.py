"""PNG of the room layer: rooms in their label's colour, names with confidence, doors.

Free cells of a labelled room take the colour of its class, of an unlabelled room one of a few
light tints (by room id, so neighbours differ; maps without place posteriors, such as the
CARMEN logs', have only unlabelled rooms); free cells outside every room the map's unknown
colour; occupied cells black, never observed space white. Thin white lines separate rooms,
doors are drawn as red cut lines and each room is named at its anchor (``office_3 88 %``).
Written atomically with matplotlib's Agg backend (no display, no pyplot state).
"""

from __future__ import annotations

import io
import os

import numpy as np

from semantic_nav.rooms.layer import RoomLayer
from semantic_nav.semantic_map import OCCUPANCY_FREE, OCCUPANCY_OCCUPIED, SemanticMap
from semantic_perception.common.atomic import atomic_write_bytes

_UNLABELLED_ROOM = (215, 215, 215)
#: Light tints of unlabelled rooms, by room id (never class colours: all pale).
_TINTS = np.array([(222, 222, 222), (204, 222, 240), (240, 222, 204), (214, 238, 214),
                   (236, 214, 236), (238, 238, 200), (206, 232, 232)], np.uint8)


def show_rgb(ax, rgb: np.ndarray, **kwargs) -> None:
    """Draw an (H, W, 3) uint8 RGB image on matplotlib axes ``ax`` with nearest-neighbour
    sampling, as palette indices (``kwargs`` go to ``imshow``, e.g. ``extent``); the same as
    ``ax.imshow(**indexed_image(rgb), **kwargs)``, which draws one image on several axes
    without indexing it again."""
    ax.imshow(**indexed_image(rgb), **kwargs)


def indexed_image(rgb: np.ndarray) -> dict:
    """``imshow`` arguments (``X``, ``cmap``, ``norm``, ``interpolation``...) that draw the
    (H, W, 3) uint8 RGB image ``rgb`` as palette indices with nearest-neighbour sampling.

    Why not ``imshow(rgb)``: matplotlib resamples an RGB(A) image in float32 RGBA at the
    output resolution (16 bytes a screen pixel, in several temporaries), the largest transient
    memory of a replay's outputs. A map picture has
    a few dozen colours, so the image goes in as one uint8 (or uint16) index per cell through
    a :class:`~matplotlib.colors.ListedColormap` of exactly those colours with ``NoNorm``, and
    matplotlib resamples a float32 copy of the indices (4 bytes a cell) instead. Nearest
    sampling of an index picks the same cell as nearest sampling of its colour, so the
    picture is the same, pixel for pixel, for about half the traced memory
    (test_rooms_render)."""
    from matplotlib.colors import ListedColormap, NoNorm

    rgb = np.asarray(rgb, np.uint8)
    packed = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8) \
        | rgb[..., 2]
    colours, index = np.unique(packed, return_inverse=True)
    if len(colours) > 65536:  # a photograph, not a map: the plain RGBA path
        return {'X': np.concatenate([rgb, np.full((*rgb.shape[:2], 1), 255, np.uint8)],
                                    axis=2), 'interpolation': 'nearest'}
    palette = np.stack([(colours >> 16) & 255, (colours >> 8) & 255, colours & 255],
                       axis=1) / 255.0
    dtype = np.uint8 if len(colours) <= 256 else np.uint16
    return {'X': index.reshape(rgb.shape[:2]).astype(dtype), 'cmap': ListedColormap(palette),
            'norm': NoNorm(), 'interpolation': 'nearest', 'interpolation_stage': 'data'}


def room_image(smap: SemanticMap, layer: RoomLayer) -> np.ndarray:
    """(H, W, 3) uint8 RGB of the room layer on ``smap``, row 0 at the origin (flip to show)."""
    occ = smap.occupancy_state()
    img = np.full((*smap.geometry.shape, 3), 255, np.uint8)
    img[occ == OCCUPANCY_FREE] = smap.labels.unknown_colour
    ids = layer.room_ids
    inside = ids > 0
    img[inside] = _TINTS[ids[inside] % len(_TINTS)]
    classes = layer.class_grid()
    labelled = classes >= 0
    if len(smap.labels):
        img[labelled] = smap.labels.colours[classes[labelled]]
    # a lighter line where two rooms meet, so neighbours of one class stay apart
    border = np.zeros(ids.shape, bool)
    border[:, 1:] |= (ids[:, 1:] != ids[:, :-1]) & (ids[:, 1:] > 0) & (ids[:, :-1] > 0)
    border[1:, :] |= (ids[1:, :] != ids[:-1, :]) & (ids[1:, :] > 0) & (ids[:-1, :] > 0)
    img[border] = (255, 255, 255)
    img[occ == OCCUPANCY_OCCUPIED] = 0
    return img


def render_rooms_png(smap: SemanticMap, layer: RoomLayer, path: str | os.PathLike, *,
                     title: str = '', dpi: int = 120) -> None:
    """Write the room layer of ``smap`` as a PNG (module doc)."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    g = smap.geometry
    extent = (g.origin_x, g.origin_x + g.width * g.resolution,
              g.origin_y, g.origin_y + g.height * g.resolution)
    aspect = g.height / max(g.width, 1)
    width_in = 10.0
    fig = Figure(figsize=(width_in, min(60.0, (width_in - 1.0) * aspect + 1.6)))
    ax = fig.subplots()
    show_rgb(ax, np.flipud(room_image(smap, layer)), extent=extent)
    for door in layer.doors:
        (x0, y0), (x1, y1) = door.endpoints
        ax.plot([x0, x1], [y0, y1], '-', color='#d62728', lw=1.6, solid_capstyle='butt')
    size = 7 if len(layer.rooms) <= 40 else 5
    for room in layer.rooms:
        text = room.name if room.label is None else f'{room.name}\n{100 * room.confidence:.0f} %'
        ax.text(*room.anchor, text, ha='center', va='center', fontsize=size,
                bbox={'boxstyle': 'round,pad=0.15', 'fc': 'white', 'ec': 'none',
                      'alpha': 0.75})
    ax.set_xlabel(f'x [m] ({g.frame_id})')
    ax.set_ylabel('y [m]')
    ax.set_title(title or f'{len(layer.rooms)} rooms, {len(layer.doors)} doors', fontsize=9)
    used = sorted({layer.class_names.index(r.label) for r in layer.rooms if r.label})
    handles = [Patch(facecolor=np.asarray(smap.labels.colours[k]) / 255.0, edgecolor='black',
                     label=smap.labels.display_names[k]) for k in used]
    if any(r.label is None for r in layer.rooms):
        handles.append(Patch(facecolor=np.asarray(_UNLABELLED_ROOM) / 255.0,
                             edgecolor='black', label='unlabelled room (light tints)'))
    handles.append(Line2D([], [], color='#d62728', lw=1.6, label='door'))
    fig.legend(handles=handles, loc='lower center', ncol=min(len(handles), 5), fontsize=8,
               frameon=False)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.14)
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=dpi, metadata={'Software': None})
    atomic_write_bytes(path, buffer.getvalue())
