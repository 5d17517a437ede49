"""Map files: map_server YAML + PGM for occupancy, and the semantic layers file.

A saved semantic map ``DIR/NAME`` is these files (a mapping session adds three more, see
:mod:`semantic_nav.mapping.outputs`):

* ``NAME.pgm`` + ``NAME.yaml`` — a map_server map (trinary: occupied 0, free 254, unknown
  205), loadable by Nav2's ``map_server`` and by :func:`read_map_server`;
* ``NAME.semantic.npz`` — the arrays, uncompressed ``.npy`` members, no pickles:
  ``occupancy`` (H, W) float32 log-odds, ``occupancy_known`` (H, W) bool, ``layers``
  (K, H, W) float32 evidence log-odds (see :mod:`semantic_nav.semantic_map`);
* ``NAME.semantic.yaml`` — the header: format and version, grid geometry, the classes (name,
  display name, colour, prior), thresholds, the SHA-256 of the ``.npz`` and free-form
  metadata. :func:`load_semantic_map` checks every field, the array shapes and the hash.

The set is saved atomically as a whole (:func:`semantic_perception.common.atomic.atomic_file_set`):
each save writes a generation ``DIR/NAME.map/<NNNNNN>/`` (a first save with ``flat_first=True``,
for one-shot outputs, writes plain files instead, manifest YAMLs last) and switches the set with
one rename of the pointer ``NAME.map/current``, every ``DIR/NAME.*`` being a symlink through
it. In a generation, ``NAME.yaml`` is standalone (``image: NAME.pgm``) and
``NAME.pinned.yaml``, which ``DIR/NAME.yaml`` shows, names the image relative to ``DIR`` and
pinned to its generation (``image: NAME.map/<NNNNNN>/NAME.pgm``), so map_server, which resolves
``image`` relative to the YAML path it was given, never pairs a YAML with the image of another
save.

Byte-identical output for identical maps: fixed zip timestamps, no compression, sorted keys.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from semantic_nav.semantic_map import (
    OCCUPANCY_FREE,
    OCCUPANCY_OCCUPIED,
    OCCUPANCY_UNKNOWN,
    GridGeometry,
    MapLabels,
    OccupancyThresholds,
    SemanticMap,
    occupancy_from_state,
)
from semantic_perception.common.atomic import (
    FileSetTarget,
    atomic_file_set,
    atomic_write_bytes,
    atomic_write_text,
    remove_stale_file_set,
)
from semantic_perception.common.config import ConfigError, load_config_file

FORMAT = 'semantic_nav/semantic_map'
VERSION = 1
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
#: Written into map_server YAML: 205 (unknown) reads back as unknown, 254 as free, 0 occupied.
MAP_SERVER_FREE_THRESH = 0.196
MAP_SERVER_OCCUPIED_THRESH = 0.65
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
#: Every file a saved map set may have, as DIR/NAME + suffix (the last three from a mapping
#: session, :mod:`semantic_nav.mapping.outputs`).
MAP_SET_SUFFIXES = ('.yaml', '.pgm', '.semantic.yaml', '.semantic.npz', '.labels.png',
                    '.graph.g2o', '.trajectory.tum')
#: DIR/NAME + this: the directory of the generations of a set saved more than once.
STORE_SUFFIX = '.map'
#: In a generation: the map_server YAML that DIR/NAME.yaml shows (image path relative to DIR).
PINNED_SUFFIX = '.pinned.yaml'
#: What save_path's NAME (and a directory a save creates) may consist of.
SAFE_NAME = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_.-]*')


class MapFileError(ValueError):
    """A map file is missing, malformed or inconsistent."""

    def __init__(self, path: str | os.PathLike, problem: str):
        super().__init__(f'{path}: {problem}')
        self.path = str(path)


# -- map_server ------------------------------------------------------------------------------

@dataclass(frozen=True)
class OccupancyImage:
    """A map_server map as read: geometry and the trinary state (H, W) int8, row 0 at origin."""

    geometry: GridGeometry
    state: np.ndarray
    probability: np.ndarray
    """(H, W) float64 p(occupied) as map_server interprets the pixels; NaN where unknown."""


def encode_pgm(gray: np.ndarray, comment: str = '') -> bytes:
    """Binary PGM (P5) of an (H, W) uint8 image, top row first."""
    gray = np.ascontiguousarray(gray, dtype=np.uint8)
    h, w = gray.shape
    header = 'P5\n' + (f'# {comment}\n' if comment else '') + f'{w} {h}\n255\n'
    return header.encode('ascii') + gray.tobytes()


def decode_pgm(data: bytes, source: str) -> np.ndarray:
    """(H, W) uint8 of a binary (P5) or ASCII (P2) 8-bit PGM."""
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b'#':
            while pos < len(data) and data[pos:pos + 1] not in (b'\n', b'\r'):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise MapFileError(source, 'truncated PGM header')
        tokens.append(data[start:pos])
    magic = tokens[0]
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError as exc:
        raise MapFileError(source, f'bad PGM header {tokens}') from exc
    if magic not in (b'P5', b'P2'):
        raise MapFileError(source, f'not a grey PGM (magic {magic!r})')
    if maxval != 255:
        raise MapFileError(source, f'only 8-bit PGM is supported (maxval {maxval})')
    if magic == b'P5':
        pixels = data[pos + 1:pos + 1 + w * h]
        if len(pixels) != w * h:
            raise MapFileError(source, f'truncated PGM: {len(pixels)} of {w * h} pixels')
        return np.frombuffer(pixels, dtype=np.uint8).reshape(h, w).copy()
    values = data[pos:].split()
    if len(values) < w * h:
        raise MapFileError(source, f'truncated PGM: {len(values)} of {w * h} pixels')
    return np.array([int(v) for v in values[:w * h]], dtype=np.uint8).reshape(h, w)


def _read_gray_image(path: Path) -> np.ndarray:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapFileError(path, f'cannot read map image: {exc.strerror or exc}') from exc
    if data[:2] in (b'P5', b'P2'):
        return decode_pgm(data, str(path))
    import cv2  # PNG and friends; only imported for non-PGM images

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MapFileError(path, 'not a readable image')
    if img.dtype != np.uint8:
        raise MapFileError(path, f'only 8-bit map images are supported, got {img.dtype}')
    if img.ndim == 3:
        # map_server averages the colour channels (alpha ignored here)
        img = np.round(img[..., :3].astype(np.float64).mean(axis=2)).astype(np.uint8)
    return img


def write_map_server(yaml_path: str | os.PathLike, state: np.ndarray, geometry: GridGeometry,
                     image_name: str | None = None) -> tuple[Path, Path]:
    """Write a trinary map_server map: ``state`` (H, W) int8 -1/0/100, row 0 at the origin.

    Returns (yaml_path, image_path). Both are written atomically, the YAML last.
    """
    yaml_path = Path(yaml_path)
    image_path = yaml_path.with_name(image_name or yaml_path.with_suffix('.pgm').name)
    atomic_write_bytes(image_path, map_server_pgm(state, geometry))
    atomic_write_text(yaml_path, map_server_yaml(image_path.name, geometry))
    return yaml_path, image_path


def map_server_pgm(state: np.ndarray, geometry: GridGeometry) -> bytes:
    """The PGM of a trinary map_server map (``state`` (H, W) int8 -1/0/100, row 0 at origin)."""
    state = np.asarray(state)
    if state.shape != geometry.shape:
        raise ValueError(f'state shape {state.shape} != grid {geometry.shape}')
    gray = np.full(state.shape, PGM_UNKNOWN, dtype=np.uint8)
    gray[state == OCCUPANCY_FREE] = PGM_FREE
    gray[state == OCCUPANCY_OCCUPIED] = PGM_OCCUPIED
    return encode_pgm(np.flipud(gray), 'semantic_nav map_server map')


def map_server_yaml(image: str, geometry: GridGeometry) -> str:
    """map_server YAML text for a trinary map whose image is ``image`` (relative to the YAML)."""
    # a plain scalar where it is one; else a double-quoted (JSON) string, valid YAML too
    image_text = image if re.fullmatch(r'[A-Za-z0-9_][A-Za-z0-9_./-]*', image) \
        else json.dumps(image)
    return (f'image: {image_text}\n'
            f'mode: trinary\n'
            f'resolution: {_fmt(geometry.resolution)}\n'
            f'origin: [{_fmt(geometry.origin_x)}, {_fmt(geometry.origin_y)}, 0.0]\n'
            f'negate: 0\n'
            f'occupied_thresh: {MAP_SERVER_OCCUPIED_THRESH}\n'
            f'free_thresh: {MAP_SERVER_FREE_THRESH}\n')


def _fmt(value: float) -> str:
    return repr(float(value))


def read_map_server(yaml_path: str | os.PathLike, frame_id: str = 'map') -> OccupancyImage:
    """Read a map_server YAML + image with map_server's semantics (trinary, scale or raw)."""
    yaml_path = Path(yaml_path)
    try:
        root = load_config_file(yaml_path)
        image_rel = root.get_str('image')
        mode = root.get_str('mode', 'trinary', choices=('trinary', 'scale', 'raw'))
        resolution = root.get_float('resolution', min=0.0, min_inclusive=False)
        origin = root.get_float_list('origin', length=3)
        negate_value = root.value.get('negate', 0)
        negate = int(root.get_bool('negate')) if isinstance(negate_value, bool) \
            else root.get_int('negate', 0, min=0, max=1)
        occupied_thresh = root.get_float('occupied_thresh', 0.65, min=0.0, max=1.0)
        free_thresh = root.get_float('free_thresh', 0.25, min=0.0, max=1.0)
    except ConfigError as exc:
        raise MapFileError(yaml_path, f'bad map YAML: {exc.problem} ({exc.key})') from exc
    if abs(origin[2]) > 1e-9:
        raise MapFileError(yaml_path, f'rotated map origins are not supported (yaw {origin[2]})')
    image_path = (yaml_path.parent / image_rel) if not os.path.isabs(image_rel) \
        else Path(image_rel)
    gray = np.flipud(_read_gray_image(image_path))
    geometry = GridGeometry(resolution, origin[0], origin[1], gray.shape[1], gray.shape[0],
                            frame_id)
    shade = gray.astype(np.float64) / 255.0
    occ = shade if negate else 1.0 - shade
    state = np.full(gray.shape, OCCUPANCY_UNKNOWN, dtype=np.int8)
    probability = np.full(gray.shape, np.nan)
    if mode == 'raw':
        valid = gray <= 100
        state[valid & (gray >= occupied_thresh * 100)] = OCCUPANCY_OCCUPIED
        state[valid & (gray <= free_thresh * 100)] = OCCUPANCY_FREE
        probability[valid] = gray[valid] / 100.0
    else:
        occupied = occ > occupied_thresh
        free = occ < free_thresh
        state[occupied] = OCCUPANCY_OCCUPIED
        state[free] = OCCUPANCY_FREE
        probability[occupied | free] = occ[occupied | free]
        if mode == 'scale':
            between = ~(occupied | free)
            probability[between] = occ[between]
    return OccupancyImage(geometry, state, probability)


# -- semantic map ----------------------------------------------------------------------------

@dataclass(frozen=True)
class SavedMap:
    """Paths of one saved semantic map."""

    header: Path
    arrays: Path
    occupancy_yaml: Path
    occupancy_image: Path


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w', compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f'{name}.npy', date_time=_ZIP_TIME)
            info.external_attr = 0o644 << 16
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]),
                                      allow_pickle=False)
            zf.writestr(info, member.getvalue())
    return buffer.getvalue()


def map_base(base: str | os.PathLike) -> Path:
    """``DIR/NAME`` of a map set, given it or one of its YAMLs; ValueError for a NAME no file
    name can carry safely (empty, ``.``/``..``, control characters)."""
    base = Path(base)
    name = base.name
    for suffix in ('.semantic.yaml', '.yaml'):
        if name.endswith(suffix):
            name = name[:-len(suffix)]
    if name in ('', '.', '..') or any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise ValueError(f'map name {name!r}: not usable as a file name')
    return base.with_name(name)


def map_set_links(name: str) -> dict[str, str]:
    """{file name in DIR: file name in a generation} for every file of set ``name``."""
    links = {name + suffix: name + suffix for suffix in MAP_SET_SUFFIXES}
    links[name + '.yaml'] = name + PINNED_SUFFIX
    return links


@contextlib.contextmanager
def saving_map_set(smap: SemanticMap, base: str | os.PathLike, *, flat_first: bool = False
                   ) -> Iterator[FileSetTarget]:
    """Save ``smap`` as the map set ``DIR/NAME`` (see module doc), atomically as a whole.

    ``flat_first``: a first save (no set ``NAME`` in ``DIR`` yet) writes plain files instead
    of a generation (for a directory that is itself published atomically, or copied around;
    :func:`semantic_perception.common.atomic.atomic_file_set`).

    Writes the PGM and the arrays, yields where the caller writes further files of the set
    (names from :data:`MAP_SET_SUFFIXES`), then writes the YAMLs, header last, and publishes
    the set. If the block raises, readers keep the old set.
    """
    base = map_base(base)
    name = base.name
    with atomic_file_set(base.parent, name + STORE_SUFFIX, map_set_links(name),
                         flat_first=flat_first) as target:
        target.write_bytes(f'{name}.pgm', map_server_pgm(smap.occupancy_state(), smap.geometry))
        payload = _npz_bytes({'occupancy': smap.occupancy.astype(np.float32),
                              'occupancy_known': smap.occupancy_known.astype(bool),
                              'layers': smap.layers.astype(np.float32)})
        target.write_bytes(f'{name}.semantic.npz', payload)
        yield target
        target.write_text(f'{name}.yaml', map_server_yaml(f'{name}.pgm', smap.geometry))
        if target.prefix:
            target.write_text(f'{name}{PINNED_SUFFIX}', map_server_yaml(
                f'{target.prefix}{name}.pgm', smap.geometry))
        target.write_text(f'{name}.semantic.yaml', _header_text(smap, name, payload))


def save_semantic_map(smap: SemanticMap, base: str | os.PathLike, *, flat_first: bool = True
                      ) -> SavedMap:
    """Save ``smap`` as ``base.{pgm,yaml,semantic.npz,semantic.yaml}`` (see module doc);
    ``flat_first`` as in :func:`saving_map_set` (plain files on a first save by default here:
    the CLIs' and tests' one-off maps)."""
    base = map_base(base)
    with saving_map_set(smap, base, flat_first=flat_first):
        pass
    return saved_map_paths(base)


def saved_map_paths(base: str | os.PathLike) -> SavedMap:
    """The paths a reader opens of the map set ``DIR/NAME``."""
    base = map_base(base)
    name = base.name
    return SavedMap(base.with_name(f'{name}.semantic.yaml'),
                    base.with_name(f'{name}.semantic.npz'), base.with_name(f'{name}.yaml'),
                    base.with_name(f'{name}.pgm'))


def remove_stale_map_files(base: str | os.PathLike, keep_previous: bool = True) -> None:
    """Remove what interrupted saves of the map set ``DIR/NAME`` left (temporary files,
    partial generations), and superseded generations but the newest (unless not
    ``keep_previous``). Every save does this first; a node may call it at start."""
    base = map_base(base)
    remove_stale_file_set(base.parent, base.name + STORE_SUFFIX, map_set_links(base.name),
                          keep_previous)


def _header_text(smap: SemanticMap, name: str, payload: bytes) -> str:
    g = smap.geometry
    header = {
        'format': FORMAT,
        'version': VERSION,
        'occupancy_map': f'{name}.yaml',
        'arrays': f'{name}.semantic.npz',
        'arrays_sha256': hashlib.sha256(payload).hexdigest(),
        'frame_id': g.frame_id,
        'resolution': float(g.resolution),
        'origin': [float(g.origin_x), float(g.origin_y), 0.0],
        'width': g.width,
        'height': g.height,
        'stamp_ns': int(smap.stamp_ns),
        'label_threshold': float(smap.label_threshold),
        'occupancy_thresholds': {'occupied': float(smap.thresholds.occupied),
                                 'free': float(smap.thresholds.free)},
        'layer_encoding': 'evidence log-odds e_k = L_k - logit(prior_k); '
                          'p_k = sigmoid(e_k + logit(prior_k))',
        'classes': [{'name': n, 'display_name': d, 'colour': [int(v) for v in c],
                     'prior': float(p)}
                    for n, d, c, p in zip(smap.labels.names, smap.labels.display_names,
                                          smap.labels.colours, smap.labels.prior)],
        'unknown_colour': [int(v) for v in smap.labels.unknown_colour],
        'metadata': _plain(smap.metadata),
    }
    return '# semantic_nav semantic map; see docs/interfaces.md\n' + yaml.safe_dump(
        header, sort_keys=False, default_flow_style=None, width=99)


class SavePathError(ValueError):
    """A requested save path is refused (see :func:`check_save_path`)."""


def check_save_path(path: str, save_directory: str = '', startup_path: str = '') -> Path:
    """``DIR/NAME`` as requested by ``path`` if a save there is allowed, else SavePathError.

    Allowed: NAME of :data:`SAFE_NAME` characters; the directory, once symlinks are resolved,
    inside ``save_directory`` (relative paths are relative to the working directory; '' = the
    directory of ``startup_path``), with every directory a save would create of
    :data:`SAFE_NAME` characters too; no ``..`` component, except in ``startup_path`` itself
    (the operator's own value).
    """
    if not path:
        raise SavePathError('save_path is empty')
    requested = Path(path)
    name = '' if path.endswith(os.sep) else requested.name
    if not SAFE_NAME.fullmatch(name):
        raise SavePathError(f'map name {name!r} may only consist of A-Z a-z 0-9 _ . - '
                            '(and not start with . or -)')
    if '..' in requested.parts and path != startup_path:
        raise SavePathError(f"'..' is not allowed in save_path {path!r}")
    allowed = Path(os.path.realpath(save_directory or os.path.dirname(startup_path) or '.'))
    parent = Path(os.path.realpath(requested.parent))
    if not parent.is_relative_to(allowed):
        raise SavePathError(f'{parent} is outside the save directory {allowed} '
                            '(parameter save_directory)')
    existing = parent
    while not existing.exists():
        existing = existing.parent
    for part in parent.relative_to(existing).parts:
        if not SAFE_NAME.fullmatch(part):
            raise SavePathError(f'directory name {part!r} may only consist of A-Z a-z 0-9 _ . - '
                                '(and not start with . or -)')
    return requested


def _plain(value: Any) -> Any:
    """Metadata as YAML-safe plain types (numpy scalars/arrays converted)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def load_semantic_map(path: str | os.PathLike) -> SemanticMap:
    """Load a semantic map from its ``.semantic.yaml`` header, or an occupancy-only map from a
    map_server ``.yaml`` (then the map has no classes and every free cell is unlabelled).

    ``path`` may also be the base name (``DIR/NAME``). Every problem raises MapFileError.
    """
    path = Path(path)
    if not path.suffix:
        path = path.with_name(path.name + '.semantic.yaml')
    if not path.is_file():
        raise MapFileError(path, 'file not found')
    if not path.name.endswith('.semantic.yaml'):
        occ = read_map_server(path)
        labels = MapLabels((), (), np.zeros((0, 3), np.uint8), np.zeros(0))
        occupancy, known = occupancy_from_state(occ.state, occ.probability)
        return SemanticMap(occ.geometry, labels, occupancy, known,
                           np.zeros((0, *occ.geometry.shape), np.float32),
                           metadata={'source': str(path)})
    # the header of the generation the set shows now, and the arrays next to it: a save that
    # switches the set meanwhile cannot pair this header with another save's arrays
    resolved = Path(os.path.realpath(path))
    try:
        return _load_semantic(resolved if resolved.is_file() else path, path)
    except ConfigError as exc:
        raise MapFileError(path, f'{exc.key}: {exc.problem}' if exc.key else exc.problem) \
            from exc


def _load_semantic(path: Path, given: Path) -> SemanticMap:
    root = load_config_file(path)
    fmt = root.get_str('format')
    if fmt != FORMAT:
        raise root.error(f'not a semantic map header (format {fmt!r}, expected {FORMAT!r})',
                         'format')
    version = root.get_int('version')
    if version != VERSION:
        raise root.error(f'unsupported version {version} (this release reads {VERSION})',
                         'version')
    origin = root.get_float_list('origin', length=3)
    geometry = GridGeometry(root.get_float('resolution', min=0.0, min_inclusive=False),
                            origin[0], origin[1], root.get_int('width', min=0),
                            root.get_int('height', min=0), root.get_str('frame_id', 'map'))
    names, display, colours, prior = [], [], [], []
    for node in root.child('classes').elements():
        node.require_mapping()
        names.append(node.get_str('name'))
        display.append(node.get_str('display_name', names[-1]))
        colours.append(node.get_float_list('colour', length=3, min=0, max=255))
        prior.append(node.get_float('prior', min=0.0, max=1.0))
    try:
        labels = MapLabels(tuple(names), tuple(display), np.array(colours, np.uint8)
                           .reshape(-1, 3), np.array(prior, np.float64),
                           tuple(int(v) for v in root.get_float_list(
                               'unknown_colour', [128, 128, 128], length=3, min=0, max=255)))
    except ValueError as exc:
        raise root.error(str(exc), 'classes') from exc
    thresholds_node = root.mapping('occupancy_thresholds', required=False)
    thresholds = OccupancyThresholds() if thresholds_node is None else OccupancyThresholds(
        thresholds_node.get_float('occupied', min=0.0, max=1.0),
        thresholds_node.get_float('free', min=0.0, max=1.0))

    arrays_path = path.with_name(root.get_str('arrays'))
    if not arrays_path.exists() and given.with_name(arrays_path.name).exists():
        arrays_path = given.with_name(arrays_path.name)   # next to a symlinked header
    try:
        payload = arrays_path.read_bytes()
    except OSError as exc:
        raise MapFileError(arrays_path, f'cannot read map arrays: {exc.strerror or exc}') \
            from exc
    expected = root.get_str('arrays_sha256')
    if hashlib.sha256(payload).hexdigest() != expected:
        raise MapFileError(arrays_path, 'SHA-256 does not match the header: the arrays file '
                           'is corrupt, truncated or from another save')
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in ('occupancy', 'occupancy_known', 'layers')}
    except (KeyError, ValueError, OSError, zipfile.BadZipFile) as exc:
        raise MapFileError(arrays_path, f'malformed arrays file: {exc}') from exc
    metadata_node = root.child('metadata', required=False)
    metadata = metadata_node.value if metadata_node is not None and \
        isinstance(metadata_node.value, dict) else {}
    try:
        return SemanticMap(geometry, labels, arrays['occupancy'], arrays['occupancy_known'],
                           arrays['layers'],
                           label_threshold=root.get_float('label_threshold', 0.5, min=0.0,
                                                          max=1.0, min_inclusive=False,
                                                          max_inclusive=False),
                           thresholds=thresholds, stamp_ns=root.get_int('stamp_ns', 0, min=0),
                           metadata=metadata)
    except ValueError as exc:
        raise MapFileError(arrays_path, f'arrays do not match the header: {exc}') from exc
