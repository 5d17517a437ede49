"""Map sets are saved atomically as a whole: readers see the complete old set or the complete new
one, a kill -9 at any moment keeps the old one, leftovers go at the next save; ~/save_map only
writes inside its save directory."""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import shutil
import signal
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from map_set_helpers import SHAPE, VERSIONS, FakeMapper, save_forever, version_map

from semantic_nav.map_files import (
    MAP_SET_SUFFIXES,
    PINNED_SUFFIX,
    SavePathError,
    check_save_path,
    load_semantic_map,
    map_base,
    map_server_yaml,
    read_map_server,
    remove_stale_map_files,
    save_semantic_map,
    saving_map_set,
)
from semantic_nav.mapping.outputs import save_mapping
from semantic_nav.semantic_map import GridGeometry

SMALL = (30, 40)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fingerprint(directory: Path, name: str) -> dict:
    """What a reader gets of the set DIR/NAME through the names users open: every file's bytes
    (NAME.yaml as map_server reads it: its keys and the image it names, resolved relative to
    DIR), the map our loader returns and the map map_server's semantics give."""
    fp = {}
    try:
        for suffix in MAP_SET_SUFFIXES:
            path = directory / f'{name}{suffix}'
            if suffix == '.yaml':
                fields = yaml.safe_load(path.read_text())
                image = fields.pop('image')
                fp[suffix] = (sorted(fields.items()), _sha((directory / image).read_bytes()))
            else:
                fp[suffix] = _sha(path.read_bytes())
        smap = load_semantic_map(directory / f'{name}.semantic.yaml')
        fp['loaded'] = (smap.metadata.get('version'), _sha(smap.layers.tobytes()))
        fp['map_server'] = _sha(read_map_server(directory / f'{name}.yaml').state.tobytes())
    except Exception as exc:  # reported as the outcome: missing or refused
        return {'error': f'{type(exc).__name__}: {exc}'}
    return fp


def _layout(directory: Path) -> tuple[list[str], list[str]]:
    store = directory / 'm.map'
    return sorted(os.listdir(directory)), sorted(os.listdir(store)) if store.exists() else []


# -- the mechanism ---------------------------------------------------------------------------

def test_first_save_is_flat_later_saves_switch_generations(tmp_path):
    save_mapping(FakeMapper(0, SMALL), tmp_path / 'm')
    names = sorted(f'm{s}' for s in MAP_SET_SUFFIXES)
    assert _layout(tmp_path) == (names, [])      # the previous layout: plain files
    assert not any(p.is_symlink() for p in tmp_path.iterdir())
    first = fingerprint(tmp_path, 'm')

    save_mapping(FakeMapper(1, SMALL), tmp_path / 'm')
    top, store = _layout(tmp_path)
    assert top == sorted([*names, 'm.map'])
    assert store == ['000001', '000002', 'current']   # adopted old set, new set, pointer
    assert os.readlink(tmp_path / 'm.map' / 'current') == '000002'
    for suffix in MAP_SET_SUFFIXES:
        inner = PINNED_SUFFIX if suffix == '.yaml' else suffix
        assert os.readlink(tmp_path / f'm{suffix}') == f'm.map/current/m{inner}'
    new = fingerprint(tmp_path, 'm')
    assert 'error' not in new and new != first
    assert new == fingerprint_of_flat(tmp_path / 'ref', 1)
    # the previous set stays whole until the next save: readers that resolved it finish
    assert load_semantic_map(tmp_path / 'm.map' / '000001' / 'm.semantic.yaml').metadata == \
        {'version': 0}

    save_mapping(FakeMapper(2, SMALL), tmp_path / 'm')
    assert _layout(tmp_path)[1] == ['000002', '000003', 'current']
    assert fingerprint(tmp_path, 'm') == fingerprint_of_flat(tmp_path / 'ref2', 2)


def fingerprint_of_flat(directory: Path, version: int, shape=SMALL) -> dict:
    save_mapping(FakeMapper(version, shape), directory / 'm')
    return fingerprint(directory, 'm')


def test_map_server_sees_one_generation_and_each_generation_stands_alone(tmp_path):
    smap = version_map(1, SMALL)
    save_semantic_map(version_map(0, SMALL), tmp_path / 'm')
    save_semantic_map(smap, tmp_path / 'm')
    text = (tmp_path / 'm.yaml').read_text()
    assert text.startswith('image: m.map/000002/m.pgm\n')   # relative to DIR, pinned
    np.testing.assert_array_equal(read_map_server(tmp_path / 'm.yaml').state,
                                  smap.occupancy_state())
    # a generation is a complete set of the previous layout: copy it anywhere and load it
    copy = tmp_path / 'copy'
    shutil.copytree(tmp_path / 'm.map' / 'current', copy)
    np.testing.assert_array_equal(read_map_server(copy / 'm.yaml').state,
                                  smap.occupancy_state())
    assert load_semantic_map(copy / 'm').metadata == {'version': 1}


def test_a_reader_that_resolved_the_old_set_reads_it_whole(tmp_path):
    save_semantic_map(version_map(0, SMALL), tmp_path / 'm')
    save_semantic_map(version_map(1, SMALL), tmp_path / 'm')
    header = Path(os.path.realpath(tmp_path / 'm.semantic.yaml'))   # what the loader pins
    save_semantic_map(version_map(2, SMALL), tmp_path / 'm')
    assert load_semantic_map(header).metadata == {'version': 1}
    assert load_semantic_map(tmp_path / 'm').metadata == {'version': 2}


def test_an_old_layout_set_is_adopted_unchanged(tmp_path):
    save_mapping(FakeMapper(0, SMALL), tmp_path / 'm')   # exactly the previous release's files
    old = {p.name: (p.read_bytes(), p.stat().st_ino) for p in tmp_path.iterdir()}
    save_mapping(FakeMapper(1, SMALL), tmp_path / 'm')
    adopted = tmp_path / 'm.map' / '000001'
    for name, (data, inode) in old.items():
        kept = adopted / (name.replace('.yaml', PINNED_SUFFIX) if name == 'm.yaml' else name)
        assert kept.read_bytes() == data and kept.stat().st_ino == inode, name  # hard links
    # a regular file written over a link (e.g. by an older release) is adopted too
    (tmp_path / 'm.trajectory.tum').unlink()
    (tmp_path / 'm.trajectory.tum').write_text('1.0 0 0 0 0 0 0 1\n')
    save_mapping(FakeMapper(2, SMALL), tmp_path / 'm')
    assert (tmp_path / 'm.map' / '000003' / 'm.trajectory.tum').read_text() == \
        '1.0 0 0 0 0 0 0 1\n'
    assert fingerprint(tmp_path, 'm') == fingerprint_of_flat(tmp_path / 'ref', 2)
    assert _layout(tmp_path)[1] == ['000003', '000004', 'current']


def test_a_failing_save_keeps_the_old_set_and_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), saving_map_set(version_map(0, SMALL), tmp_path / 'm'):
        raise RuntimeError('disk pulled')
    assert os.listdir(tmp_path) == []            # a first save that fails leaves no files
    save_mapping(FakeMapper(0, SMALL), tmp_path / 'm')
    save_mapping(FakeMapper(1, SMALL), tmp_path / 'm')
    before = fingerprint(tmp_path, 'm')
    layout = _layout(tmp_path)
    with pytest.raises(RuntimeError), saving_map_set(version_map(2, SMALL), tmp_path / 'm'):
        raise RuntimeError('disk pulled')
    assert fingerprint(tmp_path, 'm') == before
    assert _layout(tmp_path) == (layout[0], ['000002', 'current'])   # superseded one gone


def test_leftovers_of_interrupted_saves_are_removed(tmp_path):
    save_semantic_map(version_map(0, SMALL), tmp_path / 'm')
    save_semantic_map(version_map(1, SMALL), tmp_path / 'm')
    store = tmp_path / 'm.map'
    planted = [tmp_path / '.m.semantic.npz.abc_1234.tmp', tmp_path / '.m.yaml.link',
               store / '.partial-000003' / 'm.pgm', store / '000004' / 'm.pgm',
               store / '.current.link']
    for path in planted:
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(b'x' * 1000)
    other = tmp_path / '.other.yaml.abcdefgh.tmp'   # not ours
    other.write_text('x')
    remove_stale_map_files(tmp_path / 'm')
    assert _layout(tmp_path) == (sorted(['.other.yaml.abcdefgh.tmp', 'm.map', 'm.pgm', 'm.yaml',
                                         'm.semantic.npz', 'm.semantic.yaml']),
                                 ['000001', '000002', 'current'])
    remove_stale_map_files(tmp_path / 'm', keep_previous=False)
    assert _layout(tmp_path)[1] == ['000002', 'current']
    assert load_semantic_map(tmp_path / 'm').metadata == {'version': 1}


def test_names_that_no_file_name_carries_are_refused_and_others_are_quoted():
    for bad in ('of\nfice', '', '..', 'a\x00b'):
        with pytest.raises(ValueError, match='map name'):
            map_base(Path('/tmp') / bad if bad else Path(''))
    text = map_server_yaml('my map: #1.pgm', GridGeometry(0.1, 0, 0, 2, 2))
    assert yaml.safe_load(text)['image'] == 'my map: #1.pgm'


# -- kill -9 ---------------------------------------------------------------------------------

def _phase(directory: Path, current_before: str | None) -> str:
    """Where a kill left the save, from what is on disk."""
    store = directory / 'm.map'
    names = os.listdir(store) if store.exists() else []
    pointer = os.readlink(store / 'current') if 'current' in names else None
    if pointer != current_before:
        return 'after the switch' if current_before is not None else 'after adopting the flat set'
    if any(n.startswith('.partial-') for n in names):
        return 'writing a generation'
    if any(n.isdigit() and pointer is not None and int(n) > int(pointer) for n in names):
        return 'published, before the switch'
    return 'between saves'


class Saver:
    """A process that saves the set at ``base`` in a loop (:func:`save_forever`), forked from a
    server that has imported everything, so that a round costs no interpreter start."""

    def __init__(self, base: Path, first_version: int, flat_first: bool = True):
        ctx = multiprocessing.get_context('forkserver')
        ctx.set_forkserver_preload(['map_set_helpers', 'semantic_nav.mapping.outputs', 'cv2'])
        self.progress = ctx.Array('i', 3, lock=False)
        self.process = ctx.Process(target=save_forever, daemon=True,
                                   args=(str(base), first_version, self.progress, flat_first))
        self.process.start()
        deadline = time.monotonic() + 60
        while not self.progress[0]:
            assert self.process.is_alive() and time.monotonic() < deadline, 'saver failed'
            time.sleep(0.001)

    def kill(self) -> tuple[int, int]:
        """SIGKILL it; (saves started, saves completed)."""
        os.kill(self.process.pid, signal.SIGKILL)
        self.process.join()
        assert self.process.exitcode == -signal.SIGKILL, 'the saving process failed'
        return self.progress[1], self.progress[2]


@pytest.mark.slow
def test_kill_9_at_random_moments_never_mixes_or_loses_the_set(tmp_path):
    """A process saves map sets in a loop; SIGKILL it at a seeded random moment within its
    first one and a half saves, 20 times. After each kill what loads is exactly the old or
    exactly the new set; every fourth round starts again from a previous-layout (flat) set, so
    kills also hit the save that adopts it. The next complete save leaves no leftovers."""
    rng = np.random.default_rng(20240611)
    refs = {v: fingerprint_of_flat(tmp_path / f'ref{v}', v, shape=SHAPE) for v in range(VERSIONS)}
    assert not any('error' in fp for fp in refs.values())
    base = tmp_path / 'set' / 'm'
    save_mapping(FakeMapper(0), base)
    save_mapping(FakeMapper(1), base)
    current = 1
    # the kill window: one and a half saves, as timed on this machine
    saver = Saver(base, current + 1)
    t0 = time.monotonic()
    while saver.progress[2] == 0:
        time.sleep(0.001)
    window_s = 1.5 * (time.monotonic() - t0)
    current = (current + saver.kill()[1]) % VERSIONS
    outcomes: Counter[str] = Counter()
    phases: Counter[str] = Counter()
    for round_ in range(20):
        if round_ % 4 == 3:   # back to a flat set of the current version
            shutil.rmtree(base.parent)
            shutil.copytree(tmp_path / f'ref{current}', base.parent)
        store = base.parent / 'm.map'
        pointer = os.readlink(store / 'current') if store.exists() else None
        saver = Saver(base, current + 1)
        time.sleep(rng.uniform(0.0, window_s))
        started, done = saver.kill()
        old = (current + done) % VERSIONS
        new = (old + 1) % VERSIONS if started > done else None
        got = fingerprint(base.parent, 'm')
        if got == refs[old]:
            outcome = 'old'
        elif new is not None and got == refs[new]:
            outcome = 'new'
        else:
            pytest.fail(f'round {round_}: after {done} complete saves the set is neither the '
                        f'old (version {old}) nor the new one: {got.get("error", got)}; '
                        f'{_layout(base.parent)}')
        current = old if outcome == 'old' else new
        outcomes[outcome] += 1
        phase = _phase(base.parent, pointer) if done == 0 else f'in save {done + 1}'
        phases[f'{phase}: {outcome}'] += 1
        # leftovers do not pile up: at most one interrupted save's worth
        top, names = _layout(base.parent)
        assert sum(n[0].isdigit() for n in names) <= 3 and \
            sum(n.startswith('.') for n in names) <= 2, names
        assert sum(n.startswith('.') for n in top) <= 2 * len(MAP_SET_SUFFIXES), top
    print(f'\nkill -9, 20 kills within {window_s:.2f} s of the start: {dict(outcomes)}; '
          f'{dict(sorted(phases.items()))}')
    assert outcomes['old'] + outcomes['new'] == 20
    save_mapping(FakeMapper(current + 1), base)
    top, names = _layout(base.parent)
    assert top == sorted([f'm{s}' for s in MAP_SET_SUFFIXES] + ['m.map'])
    assert len(names) == 3 and names[-1] == 'current' and all(n.isdigit() for n in names[:2])
    assert sorted(os.listdir(base.parent / 'm.map' / 'current')) == sorted(
        [f'm{s}' for s in MAP_SET_SUFFIXES] + [f'm{PINNED_SUFFIX}'])
    assert fingerprint(base.parent, 'm') == refs[(current + 1) % VERSIONS]


@pytest.mark.slow
def test_kill_9_during_a_first_save_leaves_no_set_or_the_whole_set(tmp_path):
    """The node's saves (``flat_first=False``) write a generation even the first time: a kill
    at a seeded random moment of the first save of a set into an empty directory leaves
    either no file of the set or a complete set, 12 times; the next save cleans up."""
    rng = np.random.default_rng(20261217)
    refs = {v: fingerprint_of_flat(tmp_path / f'ref{v}', v, shape=SHAPE) for v in range(VERSIONS)}
    base = tmp_path / 'set' / 'm'
    saver = Saver(base, 1, flat_first=False)
    t0 = time.monotonic()
    while saver.progress[2] == 0:
        time.sleep(0.001)
    window_s = 2.0 * (time.monotonic() - t0)   # the first save and part of the second
    saver.kill()
    outcomes: Counter[str] = Counter()
    for round_ in range(12):
        shutil.rmtree(base.parent)
        saver = Saver(base, 1, flat_first=False)
        time.sleep(rng.uniform(0.0, window_s))
        started, done = saver.kill()
        visible = [f'm{s}' for s in MAP_SET_SUFFIXES if (base.parent / f'm{s}').exists()]
        if not visible:
            assert done == 0, f'round {round_}: {done} saves completed but no file shows'
            outcomes['no set'] += 1
            continue
        # saves write versions 1, 2, ...: the set is the last complete one or the one after
        got = fingerprint(base.parent, 'm')
        candidates = {done % VERSIONS, (done + 1) % VERSIONS} if started > done else \
            {done % VERSIONS}
        if done == 0:
            candidates.discard(0)
        assert any(got == refs[v] for v in candidates), (
            f'round {round_}: after {done} complete saves part of a set is visible: '
            f'{visible}; {got.get("error", got)}; {_layout(base.parent)}')
        outcomes['whole set'] += 1
    print(f'\nkill -9 in a first save, 12 kills within {window_s:.2f} s: {dict(outcomes)}')
    save_mapping(FakeMapper(1), base, flat_first=False)
    top, names = _layout(base.parent)
    assert top == sorted([f'm{s}' for s in MAP_SET_SUFFIXES] + ['m.map'])
    assert not any(n.startswith('.') for n in names) and names[-1] == 'current'
    assert fingerprint(base.parent, 'm') == refs[1]


def test_a_first_save_as_a_generation(tmp_path):
    """flat_first=False (the node): the first save is already a generation behind links."""
    save_mapping(FakeMapper(0, SMALL), tmp_path / 'm', flat_first=False)
    top, store = _layout(tmp_path)
    assert top == sorted([f'm{s}' for s in MAP_SET_SUFFIXES] + ['m.map'])
    assert store == ['000001', 'current']
    assert all((tmp_path / f'm{s}').is_symlink() for s in MAP_SET_SUFFIXES)
    assert fingerprint(tmp_path, 'm') == fingerprint_of_flat(tmp_path / 'ref', 0)
    save_mapping(FakeMapper(1, SMALL), tmp_path / 'm', flat_first=False)
    assert _layout(tmp_path)[1] == ['000001', '000002', 'current']
    assert fingerprint(tmp_path, 'm') == fingerprint_of_flat(tmp_path / 'ref1', 1)


# -- save_path safety ------------------------------------------------------------------------

def test_check_save_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'maps').mkdir()
    (tmp_path / 'outside').mkdir()
    os.symlink(tmp_path / 'outside', tmp_path / 'maps' / 'escape')
    startup = str(tmp_path / 'maps' / 'office')
    allowed = [startup, str(tmp_path / 'maps' / 'lab'), str(tmp_path / 'maps' / 'f2' / 'lab'),
               'maps/lab', 'maps/v1.2_x-y']
    for path in allowed:
        assert check_save_path(path, '', startup) == Path(path)
    refused = {'../x': "'..' is not allowed", 'maps/../maps/x': "'..' is not allowed",
               str(tmp_path / 'outside' / 'x'): 'outside the save directory',
               '/etc/x': 'outside the save directory', 'x': 'outside the save directory',
               'maps/escape/x': 'outside the save directory',
               'maps/of\nfice': 'map name', 'maps/.hidden': 'map name', 'maps/a b': 'map name',
               'maps/': 'map name', 'maps/new\ndir/x': 'directory name', '': 'empty'}
    for path, problem in refused.items():
        with pytest.raises(SavePathError, match=problem):
            check_save_path(path, '', startup)
    # the operator's own start-up value may use '..'; an explicit directory; '/' = anywhere
    assert check_save_path('maps/../maps/office', '', 'maps/../maps/office')
    assert check_save_path('x', str(tmp_path), startup) == Path('x')
    assert check_save_path(str(tmp_path / 'outside' / 'x'), '/', startup)


@pytest.mark.ros
def test_save_map_service_refuses_paths_outside_the_save_directory(ros_context, tmp_path):
    from conftest import spin_until
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from semantic_nav.ros.semantic_mapper import SemanticMapperNode

    (tmp_path / 'outside').mkdir()
    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'),
        Parameter('save_path', value=str(tmp_path / 'maps' / 'office'))])
    peer = Node('peer', context=ros_context)
    save = peer.create_client(Trigger, 'semantic_mapper/save_map')
    set_params = peer.create_client(SetParameters, 'semantic_mapper/set_parameters')
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)

    def call(client, request):
        future = client.call_async(request)
        assert spin_until(executor, future.done)
        return future.result()

    def set_param(name, value):
        return call(set_params, SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])).results[0]

    try:
        assert save.wait_for_service(timeout_sec=5.0)
        assert set_params.wait_for_service(timeout_sec=5.0)
        reply = call(save, Trigger.Request())
        assert reply.success, reply.message
        for path, problem in {'../outside/x': "'..' is not allowed",
                              str(tmp_path / 'outside' / 'x'): 'outside the save directory',
                              str(tmp_path / 'maps' / 'of\nfice'): 'map name'}.items():
            assert set_param('save_path', path).successful      # any peer may set it...
            reply = call(save, Trigger.Request())
            assert not reply.success and problem in reply.message, reply.message  # ...not use
        assert os.listdir(tmp_path / 'outside') == []
        assert sorted(os.listdir(tmp_path / 'maps')) == sorted(   # the node's first save: a
            [f'office{s}' for s in MAP_SET_SUFFIXES] + ['office.map'])   # generation already
        assert not set_param('save_directory', '/').successful   # read-only
        # the node keeps going: a path inside saves
        assert set_param('save_path', str(tmp_path / 'maps' / 'floor2' / 'lab')).successful
        reply = call(save, Trigger.Request())
        assert reply.success, reply.message
        assert (tmp_path / 'maps' / 'floor2' / 'lab.semantic.yaml').is_file()
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


@pytest.mark.ros
def test_the_mapper_node_removes_leftovers_of_a_killed_save_at_start(ros_context, tmp_path):
    from rclpy.parameter import Parameter

    from semantic_nav.ros.semantic_mapper import SemanticMapperNode

    save_semantic_map(version_map(0, SMALL), tmp_path / 'm')
    save_semantic_map(version_map(1, SMALL), tmp_path / 'm')
    partial = tmp_path / 'm.map' / '.partial-000003' / 'm.pgm'
    partial.parent.mkdir()
    partial.write_bytes(b'x' * 1000)
    temporary = tmp_path / '.m.semantic.npz.abc_1234.tmp'
    temporary.write_bytes(b'x')
    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('domain', value='office'), Parameter('save_path', value=str(tmp_path / 'm'))])
    try:
        assert not partial.parent.exists() and not temporary.exists()
        assert load_semantic_map(tmp_path / 'm').metadata == {'version': 1}
    finally:
        node.destroy_node()
