"""The interface packages that ``make setup`` builds carry Jazzy's type hashes.

DDS peers compare RIHS01 type hashes: a field renamed, retyped or reordered in
``interfaces/`` would make real Nav2/tf2 nodes treat our topics as another type. Each hash the
rosidl build wrote (``share/<pkg>/<kind>/<Name>.json``) is compared with a recorded value
(where each came from: interfaces/README.md), messages also with the independent RIHS01
implementation of ``rosbags`` computed from the ``.msg`` text, and the hash rclpy announces
for a live publisher with the installed one.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARE = Path(sys.prefix) / 'share'

#: Published Jazzy hashes (interfaces/README.md says where each was found).
PUBLISHED = {
    'tf2_msgs/msg/TFMessage':
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    'nav2_msgs/msg/CostmapFilterInfo':
        'RIHS01_61ce391bf7690f76a331c01c9d5ce8ca71e6c99273b9fb75e48380f05c6dfdc8',
    'nav2_msgs/action/ComputePathToPose':
        'RIHS01_b11d50c914791956069419b8f4ad441e3c66fcfbd9461f8e87110b77dc6febe9',
    'nav2_msgs/action/ComputePathToPose_Goal':
        'RIHS01_9b2a136db06950716ad4a46b9d01bb628703cad155650c0b8233fb6a2f2783fa',
    'nav2_msgs/action/ComputePathToPose_Result':
        'RIHS01_7178b0d4da2f4d4243f3b95db1051384e4fdd2226a14518f04547b13cdfa0253',
    'nav2_msgs/action/NavigateToPose':
        'RIHS01_a56dba8a3234a1215e610180dc703ae25bbf406dded8b54887891c9732857eab',
    'nav2_msgs/action/NavigateToPose_Goal':
        'RIHS01_22a9dffbd6733011220460bd52edbc7843c8fc86282d40bc7ad3ca176a9dec10',
    'nav2_msgs/action/NavigateToPose_Result':
        'RIHS01_ddbff7fc6d1e51d774d5defdb8398a57cb23fa8709355002d676408bb4860b85',
    'nav2_msgs/action/NavigateToPose_Feedback':
        'RIHS01_9ebc544c7d41bd8c6060b191bf9f5e4ddca6c2f61ee9e04fcb62ed5d67218a33',
    'vision_msgs/msg/Detection2DArray':
        'RIHS01_214274120007f4a683866481336b70310268cfa107aebe9d594a6acf75bda968',
}

#: Computed by rosidl from these definitions and recorded once: a change must be deliberate.
RECORDED = {
    'vision_msgs/msg/BoundingBox2D':
        'RIHS01_008eacbb0cf8f26e83795547bed013eec3675485ef386ec056d80eaaf1c1ce2f',
    'vision_msgs/msg/Detection2D':
        'RIHS01_0d12b69df5c593b3455b7346fac8205437a7d4bcb09b9e0e0b2dde787ded38ea',
    'vision_msgs/msg/ObjectHypothesis':
        'RIHS01_51da43cec11c01957a64d1e05a24acd18aae7745ec30b74348ad5f6d634f7f90',
    'vision_msgs/msg/ObjectHypothesisWithPose':
        'RIHS01_41c12344c0396c48b81df12467c192d99b2a0eb1463c5c37194e4223251c80bc',
    'vision_msgs/msg/Point2D':
        'RIHS01_eab0e83f44ab4de92ceaf76dd7d0e7638f2bdd1d16ffbe16c7a136c48e407247',
    'vision_msgs/msg/Pose2D':
        'RIHS01_b0b5d1d7b4c20dd4fcde3ed1d4b289a919290572007d67a97043814db25d3648',
    'semantic_nav_msgs/action/NavigateToPlace':
        'RIHS01_703c072a429fac927ac7507b731fa2ba16b3db09234dc3cc1ade2eff20fee264',
    'semantic_nav_msgs/msg/BoostedDetection':
        'RIHS01_615f5001ac9b8951ae8dfaf8117a211c956aa8418db6f455091435924984ad3b',
    'semantic_nav_msgs/msg/BoostedDetectionArray':
        'RIHS01_b82027ea39f706e8a5aeac6ccfada10f11845f489f9008f68405864aa821684d',
    'semantic_nav_msgs/msg/PlacePosterior':
        'RIHS01_caa0548a54a59f7f7b8a540dd54c1816fb71090b7097adfa453591e7b2397d0e',
    'semantic_nav_msgs/msg/Room':
        'RIHS01_39ff2c33e3c7139fa33d91f84fc44b17dae63d0ef2a7086c0b5ab6366c9c5d6c',
    'semantic_nav_msgs/msg/RoomArray':
        'RIHS01_e724e5aed300b463b1ddd758f7d8a1052e96127205cf4fb15980f22474542324',
}


def installed_hashes(type_name: str) -> dict[str, str]:
    """Every hash in the type-description JSON that rosidl installed for ``type_name``."""
    package, kind, name = type_name.split('/')
    path = SHARE / package / kind / f'{name.split("_")[0]}.json'
    assert path.is_file(), f'{path} missing: `make setup` builds interfaces/ into the venv'
    return {h['type_name']: h['hash_string']
            for h in json.loads(path.read_text())['type_hashes']}


@pytest.mark.parametrize('type_name', sorted({**PUBLISHED, **RECORDED}))
def test_installed_type_hash_is_the_recorded_one(type_name):
    expected = {**PUBLISHED, **RECORDED}[type_name]
    assert installed_hashes(type_name)[type_name] == expected


def _msg_files() -> list[tuple[str, Path]]:
    out = []
    for path in sorted((REPO / 'interfaces').rglob('*.msg')):
        out.append((f'{path.parents[1].name}/msg/{path.stem}', path))
    return out


def test_rosbags_computes_the_same_message_hashes():
    """An independent RIHS01 implementation, fed the .msg text, agrees with rosidl."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, path in _msg_files():
        types.update(get_types_from_msg(path.read_text(), name))
    store.register({k: v for k, v in types.items() if k not in store.fielddefs})
    checked = 0
    for name, _ in _msg_files():
        assert store.hash_rihs01(name) == installed_hashes(name)[name], name
        checked += 1
    assert checked == 14


def test_the_definitions_are_jazzys_field_lists():
    """The fields a reader sees (constants too: they do not enter the hash, Nav2's BT uses
    them)."""
    from nav2_msgs.action import ComputePathToPose, NavigateToPose
    from nav2_msgs.msg import CostmapFilterInfo
    from tf2_msgs.msg import TFMessage

    assert list(TFMessage.get_fields_and_field_types()) == ['transforms']
    assert CostmapFilterInfo.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'type': 'uint8', 'filter_mask_topic': 'string',
        'base': 'float', 'multiplier': 'float'}
    assert list(ComputePathToPose.Goal.get_fields_and_field_types()) == [
        'goal', 'start', 'planner_id', 'use_start']
    assert list(ComputePathToPose.Result.get_fields_and_field_types()) == [
        'path', 'planning_time', 'error_code', 'error_msg']
    codes = {k: getattr(ComputePathToPose.Result, k) for k in (
        'NONE', 'UNKNOWN', 'INVALID_PLANNER', 'TF_ERROR', 'START_OUTSIDE_MAP',
        'GOAL_OUTSIDE_MAP', 'START_OCCUPIED', 'GOAL_OCCUPIED', 'TIMEOUT', 'NO_VALID_PATH')}
    assert list(codes.values()) == [0, *range(200, 209)]
    assert list(NavigateToPose.Goal.get_fields_and_field_types()) == ['pose', 'behavior_tree']
    assert list(NavigateToPose.Feedback.get_fields_and_field_types()) == [
        'current_pose', 'navigation_time', 'estimated_time_remaining', 'number_of_recoveries',
        'distance_remaining']


def test_a_live_publisher_announces_the_installed_hash():
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from tf2_msgs.msg import TFMessage

    context = Context()
    rclpy.init(context=context, domain_id=93)
    node = Node('hash_probe', context=context)
    try:
        node.create_publisher(TFMessage, '/tf', 10)
        deadline = time.monotonic() + 5
        infos = []
        while not infos and time.monotonic() < deadline:
            infos = node.get_publishers_info_by_topic('/tf')
            time.sleep(0.05)
        assert infos and infos[0].topic_type == 'tf2_msgs/msg/TFMessage'
        assert str(infos[0].topic_type_hash) == PUBLISHED['tf2_msgs/msg/TFMessage']
    finally:
        node.destroy_node()
        context.try_shutdown()


def _interface_build():
    sys.path.insert(0, str(REPO / 'interfaces'))
    try:
        import build as interface_build
    finally:
        sys.path.pop(0)
    return interface_build


def test_a_broken_definition_stops_the_build_with_its_first_error(tmp_path):
    interface_build = _interface_build()
    pkg = tmp_path / 'src' / 'broken_msgs'
    shutil.copytree(REPO / 'interfaces' / 'vendor' / 'tf2_msgs', pkg)
    for name in ('package.xml', 'CMakeLists.txt'):
        path = pkg / name
        path.write_text(path.read_text().replace('tf2_msgs', 'broken_msgs'))
    (pkg / 'msg' / 'TFMessage.msg').write_text('geometry_msgs/NoSuchType transforms\n')
    with pytest.raises(interface_build.BuildError) as err:
        interface_build.build_all(Path(sys.prefix), root=tmp_path / 'src',
                                  build_base=tmp_path / 'build', echo=lambda _: None)
    text = str(err.value)
    assert 'broken_msgs: build failed' in text and 'NoSuchType' in text
    assert str(tmp_path / 'build' / 'broken_msgs.log') in text
    assert not (SHARE / 'broken_msgs').exists()


def test_a_second_build_builds_nothing(tmp_path):
    """The fingerprints of the last good install are current (``make setup`` twice builds
    once)."""
    interface_build = _interface_build()
    packages = interface_build.discover()
    assert [p.name for p in packages].index('vision_msgs') < \
        [p.name for p in packages].index('semantic_nav_msgs')
    prints: dict[str, str] = {}
    for pkg in packages:
        prints[pkg.name] = interface_build.fingerprint(pkg, Path(sys.prefix), prints)
        stamp = SHARE / pkg.name / interface_build.STAMP_NAME
        assert stamp.read_text().strip() == prints[pkg.name], f'{pkg.name} is out of date'
