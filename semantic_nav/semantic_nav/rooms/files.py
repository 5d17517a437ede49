"""The room layer in a saved map set: ``NAME.rooms.yaml``, ``NAME.rooms.npz``, ``NAME.rooms.png``.

Beside the files of the map set ``DIR/NAME`` (:mod:`semantic_nav.map_files`), as a file set
of their own saved the same way (:func:`semantic_perception.common.atomic.atomic_file_set`,
generations in ``DIR/NAME.rooms.map/``; plain files on a first save with ``flat_first``), so
that maps without rooms keep exactly the files they had:

* ``NAME.rooms.npz`` — uncompressed ``.npy`` members, no pickles: ``room_ids`` (H, W) int32
  (0 = no room) and ``door_cells`` (N, 3) int32 rows (door id, row, col);
* ``NAME.rooms.yaml`` — format and version, the grid geometry, the classes, the SHA-256 of the
  ``.npz``, and per room: id, name, label (null when unlabelled), confidence, distribution over
  the classes, label source, visits, kind, cells, area [m²], centroid and anchor (x, y) [m] in
  the map frame, anchor cell (row, col), door ids; per door: id, the two room ids, the cut's
  end points (x, y) [m] and width [m];
* ``NAME.rooms.png`` — :func:`semantic_nav.rooms.render.render_rooms_png` (for people).

:func:`load_room_layer` checks the format, the geometry against the map's, the hash and every
room and door; a map set without ``NAME.rooms.yaml`` has no room layer (None). The room set is
switched right after the map set: a reader between the two switches may pair a new map with
the previous room layer, which the geometry check refuses when the grid grew.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path

import numpy as np
import yaml

from semantic_nav.map_files import MapFileError, _npz_bytes, map_base
from semantic_nav.rooms.layer import LabelledRoom, RoomDoor, RoomLayer
from semantic_nav.semantic_map import GridGeometry
from semantic_perception.common.config import ConfigError, load_config_file

FORMAT = 'semantic_nav/rooms'
VERSION = 1
YAML_SUFFIX, NPZ_SUFFIX, PNG_SUFFIX = '.rooms.yaml', '.rooms.npz', '.rooms.png'
SUFFIXES = (YAML_SUFFIX, NPZ_SUFFIX, PNG_SUFFIX)


def room_arrays_bytes(layer: RoomLayer) -> bytes:
    """The ``.rooms.npz`` payload of ``layer`` (byte-identical for identical layers)."""
    rows = [np.c_[np.full(len(d.cells), d.id), d.cells] for d in layer.doors]
    cells = np.concatenate(rows).astype(np.int32) if rows else np.zeros((0, 3), np.int32)
    return _npz_bytes({'room_ids': layer.room_ids.astype(np.int32), 'door_cells': cells})


def _r(value: float, digits: int = 6) -> float:
    return round(float(value), digits)


def room_header(layer: RoomLayer, name: str, payload: bytes) -> str:
    """The ``.rooms.yaml`` text for ``layer`` whose arrays are ``payload``."""
    g = layer.geometry
    doc = {
        'format': FORMAT, 'version': VERSION, 'frame_id': g.frame_id,
        'resolution': float(g.resolution), 'origin': [float(g.origin_x), float(g.origin_y)],
        'width': g.width, 'height': g.height, 'classes': list(layer.class_names),
        'arrays': f'{name}{NPZ_SUFFIX}',
        'arrays_sha256': hashlib.sha256(payload).hexdigest(),
        'rooms': [{
            'id': r.id, 'name': r.name, 'label': r.label, 'confidence': _r(r.confidence),
            'distribution': [_r(p) for p in r.distribution], 'source': r.source,
            'visits': r.visits, 'kind': r.kind, 'cells': r.cells, 'area_m2': _r(r.area_m2),
            'centroid': [_r(v) for v in r.centroid], 'anchor': [_r(v) for v in r.anchor],
            'anchor_cell': list(r.anchor_cell), 'doors': list(r.doors)} for r in layer.rooms],
        'doors': [{'id': d.id, 'rooms': list(d.rooms),
                   'endpoints': [[_r(v) for v in p] for p in d.endpoints],
                   'width_m': _r(d.width_m)} for d in layer.doors],
    }
    return yaml.safe_dump(doc, sort_keys=False, width=99)


def write_room_files(target, name: str, smap, layer: RoomLayer, png: bool = True) -> None:
    """Write the room files of map set ``name`` through ``target`` (anything with
    ``write_bytes(name, data)`` / ``write_text(name, text)`` / ``path(name)``, e.g. the
    :class:`~semantic_perception.common.atomic.FileSetTarget` of a map-set save); the header
    last."""
    payload = room_arrays_bytes(layer)
    target.write_bytes(f'{name}{NPZ_SUFFIX}', payload)
    if png:
        from semantic_nav.rooms.render import render_rooms_png

        render_rooms_png(smap, layer, target.path(f'{name}{PNG_SUFFIX}'),
                         title=f'{name}: {len(layer.rooms)} rooms, {len(layer.doors)} doors')
    target.write_text(f'{name}{YAML_SUFFIX}', room_header(layer, name, payload))


STORE_SUFFIX = '.rooms.map'


def save_room_layer(smap, layer: RoomLayer, base: str | os.PathLike, *, png: bool = True,
                    flat_first: bool = True) -> dict[str, Path]:
    """Save the room files of map set ``base`` (``DIR/NAME``), atomically as a set (module
    doc); {key: path}."""
    from semantic_perception.common.atomic import atomic_file_set

    base = map_base(base)
    name = base.name
    links = {name + suffix: name + suffix for suffix in SUFFIXES}
    with atomic_file_set(base.parent, name + STORE_SUFFIX, links,
                         flat_first=flat_first) as target:
        write_room_files(target, name, smap, layer, png)
    out = {'rooms_yaml': base.with_name(base.name + YAML_SUFFIX),
           'rooms_arrays': base.with_name(base.name + NPZ_SUFFIX)}
    if png:
        out['rooms_png'] = base.with_name(base.name + PNG_SUFFIX)
    return out


def room_yaml_path(path: str | os.PathLike) -> Path:
    """``DIR/NAME.rooms.yaml`` of a map set given its base, a YAML of it or the rooms YAML."""
    path = Path(path)
    if path.name.endswith(YAML_SUFFIX):
        return path
    base = map_base(path)
    return base.with_name(base.name + YAML_SUFFIX)


def load_room_layer(path: str | os.PathLike, geometry: GridGeometry | None = None,
                    class_names: tuple[str, ...] | None = None) -> RoomLayer | None:
    """The room layer of a map set (``path`` as :func:`room_yaml_path` takes), None if the set
    has none; ``geometry``/``class_names``: the map's, checked. MapFileError when malformed."""
    yaml_path = room_yaml_path(path)
    if not os.path.lexists(yaml_path):
        return None
    resolved = Path(os.path.realpath(yaml_path))
    try:
        return _load(resolved if resolved.is_file() else yaml_path, yaml_path, geometry,
                     class_names)
    except ConfigError as exc:
        raise MapFileError(yaml_path, f'{exc.key}: {exc.problem}' if exc.key else exc.problem) \
            from exc
    except (ValueError, KeyError, IndexError, TypeError) as exc:
        if isinstance(exc, MapFileError):
            raise
        raise MapFileError(yaml_path, f'malformed room layer: {exc}') from exc


def _load(path: Path, given: Path, geometry: GridGeometry | None,
          class_names: tuple[str, ...] | None) -> RoomLayer:
    if not path.is_file():
        raise MapFileError(given, 'file not found (a dangling link)')
    root = load_config_file(path)
    if root.get_str('format') != FORMAT:
        raise root.error(f'not a room layer (expected format {FORMAT!r})', 'format')
    if root.get_int('version') != VERSION:
        raise root.error(f'unsupported version (this release reads {VERSION})', 'version')
    origin = root.get_float_list('origin', length=2)
    g = GridGeometry(root.get_float('resolution', min=0.0, min_inclusive=False), origin[0],
                     origin[1], root.get_int('width', min=0), root.get_int('height', min=0),
                     root.get_str('frame_id', 'map'))
    if geometry is not None and not g.same_grid(geometry, tolerance=1e-6):
        raise MapFileError(given, f'the room layer is on another grid ({g}) than the map '
                           f'({geometry})')
    classes = tuple(root.get_str_list('classes'))
    if class_names is not None and classes != tuple(class_names):
        raise MapFileError(given, f'the room layer has classes {classes}, the map '
                           f'{tuple(class_names)}')
    arrays = path.with_name(root.get_str('arrays'))
    if not arrays.exists() and given.with_name(arrays.name).exists():
        arrays = given.with_name(arrays.name)
    try:
        payload = arrays.read_bytes()
    except OSError as exc:
        raise MapFileError(arrays, f'cannot read room arrays: {exc.strerror or exc}') from exc
    if hashlib.sha256(payload).hexdigest() != root.get_str('arrays_sha256'):
        raise MapFileError(arrays, 'SHA-256 does not match the header: the room arrays are '
                           'corrupt, truncated or from another save')
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            room_ids, door_cells = npz['room_ids'], npz['door_cells']
    except (KeyError, ValueError, OSError, zipfile.BadZipFile) as exc:
        raise MapFileError(arrays, f'malformed room arrays: {exc}') from exc
    if room_ids.shape != g.shape or door_cells.ndim != 2 or door_cells.shape[1] != 3:
        raise MapFileError(arrays, f'room arrays of shapes {room_ids.shape} / '
                           f'{door_cells.shape}, expected {g.shape} / (N, 3)')
    k = len(classes)
    rooms = []
    for node in root.child('rooms').elements():
        label = node.value.get('label') if isinstance(node.value, dict) else None
        if label is not None and label not in classes:
            raise node.error(f'label {label!r} is not one of the classes', 'label')
        distribution = np.array(node.get_float_list('distribution', length=k, min=0, max=1))
        anchor_cell = tuple(int(v) for v in node.get_float_list('anchor_cell', length=2))
        room_id = node.get_int('id', min=1)
        if not g.contains(*anchor_cell) or room_ids[anchor_cell] != room_id:
            raise node.error(f'anchor cell {anchor_cell} is not a cell of room {room_id}',
                             'anchor_cell')
        rooms.append(LabelledRoom(
            id=room_id, name=node.get_str('name'), label=label,
            confidence=node.get_float('confidence', min=0, max=1), distribution=distribution,
            source=node.get_str('source'), visits=node.get_int('visits', min=0),
            kind=node.get_str('kind'), cells=node.get_int('cells', min=0),
            area_m2=node.get_float('area_m2', min=0),
            centroid=tuple(node.get_float_list('centroid', length=2)),
            anchor=tuple(node.get_float_list('anchor', length=2)), anchor_cell=anchor_cell,
            doors=tuple(int(v) for v in node.get_float_list('doors'))))
    doors = []
    for node in root.child('doors').elements():
        door_id = node.get_int('id', min=1)
        ends = node.child('endpoints').value
        a, b = (tuple(float(v) for v in p) for p in ends)
        doors.append(RoomDoor(door_id, tuple(int(v) for v in node.get_float_list(
            'rooms', length=2)), door_cells[door_cells[:, 0] == door_id, 1:].astype(np.int64),
            (a, b), node.get_float('width_m', min=0)))
    return RoomLayer(g, classes, room_ids.astype(np.int32), tuple(rooms), tuple(doors))
