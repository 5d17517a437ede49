"""Place posterior messages: semantic_nav_msgs/PlacePosterior and the legacy JointState, both
ways, every malformed case; the definition the replay registers for bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from semantic_nav_msgs.msg import PlacePosterior as PlacePosteriorMsg
from sensor_msgs.msg import JointState

from semantic_perception.common.posterior import (
    PLACE_POSTERIOR_DEFINITION,
    PLACE_POSTERIOR_TYPE,
    PlacePosterior,
    PosteriorError,
)
from semantic_perception.ros.conversions import (
    PLACE_POSTERIOR_MSG,
    joint_state_to_posterior_msg,
    likelihood_from_msg,
    posterior_from_msg,
    posterior_to_joint_state,
    posterior_to_msg,
)

REPO = Path(__file__).resolve().parents[1]
LABELS = ('office', 'corridor', 'kitchen')
SENT = PlacePosterior(1_700_000_000_123_456_789, 'camera_optical', LABELS,
                      np.array([0.2, 0.7, 0.1]), np.array([0.5, 0.3, 0.2]), 'office',
                      'places365_alexnet')


def field_lines(text: str) -> list[str]:
    """The field (and constant) lines of a .msg text: comments and blank lines dropped."""
    lines = (line.split('#', 1)[0].strip() for line in text.splitlines())
    return [' '.join(line.split()) for line in lines if line]


def test_the_core_definition_has_the_fields_of_the_interface_file():
    msg_file = REPO / 'interfaces' / 'semantic_nav_msgs' / 'msg' / 'PlacePosterior.msg'
    assert field_lines(PLACE_POSTERIOR_DEFINITION) == field_lines(msg_file.read_text())
    assert PLACE_POSTERIOR_MSG is PlacePosteriorMsg
    assert list(PlacePosteriorMsg.get_fields_and_field_types()) == [
        'header', 'labels', 'posterior', 'likelihood', 'domain', 'source']


def test_the_bag_typestore_gives_the_installed_type_hash():
    """Bags written with it carry the RIHS01 hash real ROS 2 nodes announce for the type."""
    from test_interfaces import RECORDED

    from semantic_nav.bag_messages import typestore
    assert typestore().hash_rihs01(PLACE_POSTERIOR_TYPE) == RECORDED[PLACE_POSTERIOR_TYPE]


def test_place_posterior_round_trip():
    msg = posterior_to_msg(SENT)
    assert isinstance(msg, PlacePosteriorMsg)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert msg.header.frame_id == 'camera_optical' and list(msg.labels) == list(LABELS)
    assert (msg.domain, msg.source) == ('office', 'places365_alexnet')
    assert posterior_from_msg(msg) == SENT  # every field exactly
    without = PlacePosterior(5, 'cam', LABELS, [0.2, 0.7, 0.1])
    msg = posterior_to_msg(without)
    assert len(msg.likelihood) == 0 and msg.domain == '' and msg.source == ''
    assert posterior_from_msg(msg) == without


def test_legacy_joint_state_round_trip():
    msg = posterior_to_joint_state(SENT)
    assert isinstance(msg, JointState) and list(msg.name) == list(LABELS)
    assert len(msg.velocity) == 0 and list(msg.effort) == [0.5, 0.3, 0.2]
    back = posterior_from_msg(msg)
    assert back.labels == LABELS and back.stamp_ns == SENT.stamp_ns
    np.testing.assert_array_equal(back.probabilities, SENT.probabilities)
    np.testing.assert_array_equal(back.likelihood, SENT.likelihood)
    assert (back.domain, back.source) == ('', '')        # JointState cannot carry them
    typed = joint_state_to_posterior_msg(msg)
    assert isinstance(typed, PlacePosteriorMsg)
    assert posterior_from_msg(typed) == back


def test_recorded_bytes_decode_with_rclpy():
    """The bag player publishes recorded CDR unchanged: rosbags' encoding of the definition
    is what the rclpy message reads."""
    from rclpy.serialization import deserialize_message, serialize_message

    from semantic_nav import bag_messages as bm
    from semantic_nav.replay import convert
    recorded = bytes(bm.serialize(bm.place_posterior(
        SENT.stamp_ns, SENT.frame_id, LABELS, SENT.probabilities, SENT.likelihood, 'office',
        'places365_alexnet')))
    assert posterior_from_msg(deserialize_message(recorded, PlacePosteriorMsg)) == SENT
    # and the other way: what a live node publishes, the replay reads
    live = bm.typestore().deserialize_cdr(serialize_message(posterior_to_msg(SENT)),
                                          PLACE_POSTERIOR_TYPE)
    assert convert.posterior(live) == SENT


def _typed(**fields):
    msg = posterior_to_msg(SENT)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def _legacy(**fields):
    msg = posterior_to_joint_state(SENT)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


NAN = float('nan')
MALFORMED = [
    ('typed', {'posterior': [0.5, 0.5]}, '3 labels but 2 posterior values'),
    ('typed', {'likelihood': [0.5, 0.5]}, '3 labels but 2 likelihood values'),
    ('typed', {'posterior': [0.5, NAN, 0.5]}, 'probabilities: entry 1 is nan'),
    ('typed', {'likelihood': [0.5, 0.5, NAN]}, 'likelihood: entry 2 is nan'),
    ('typed', {'posterior': [0.5, 0.7, -0.2]}, 'entry 2 is negative'),
    ('typed', {'posterior': [0.5, 0.6, 0.1]}, 'sums to 1.2'),
    ('typed', {'likelihood': [0.5, 0.6, 0.1]}, 'likelihood: sums to 1.2'),
    ('typed', {'labels': ['office', 'office', 'kitchen']}, 'duplicate labels'),
    ('typed', {'labels': ['office', '', 'kitchen']}, 'non-empty strings'),
    ('typed', {'labels': [], 'posterior': [], 'likelihood': []}, 'non-empty vector'),
    ('legacy', {'position': [0.5, 0.5]}, '3 names but 2 probabilities'),
    ('legacy', {'effort': [0.5, 0.5]}, '3 names but 2 likelihood values'),
    ('legacy', {'position': [0.5, NAN, 0.5]}, 'entry 1 is nan'),
    ('legacy', {'position': [0.5, 0.6, 0.1]}, 'sums to 1.2'),
    ('legacy', {'velocity': [0.0, 0.0, 0.0]}, 'velocity'),
    ('legacy', {'name': ['office', 'office', 'kitchen']}, 'duplicate labels'),
]


@pytest.mark.parametrize('kind, fields, problem', MALFORMED)
def test_malformed_posteriors_name_the_problem(kind, fields, problem):
    msg = (_typed if kind == 'typed' else _legacy)(**fields)
    with pytest.raises(PosteriorError, match=problem):
        posterior_from_msg(msg)


@pytest.mark.parametrize('make', [_typed, _legacy])
def test_a_negative_stamp_is_refused(make):
    msg = make()
    msg.header.stamp.sec = -1
    with pytest.raises(PosteriorError, match='stamp_ns must be a non-negative'):
        posterior_from_msg(msg)


def test_labels_of_another_domain_are_refused_by_the_receiver():
    post = posterior_from_msg(_typed(labels=['office', 'corridor', 'garage']))
    with pytest.raises(PosteriorError, match=r"missing \['kitchen'\], unexpected \['garage'\]"):
        post.aligned_to(LABELS)


def test_likelihood_messages_of_both_types():
    typed = likelihood_from_msg(_typed(likelihood=[2.0, 6.0, 2.0]))
    np.testing.assert_allclose(typed.likelihood, [0.2, 0.6, 0.2])
    np.testing.assert_array_equal(typed.probabilities, typed.likelihood)
    assert (typed.domain, typed.source) == ('office', 'places365_alexnet')
    # an empty likelihood: the posterior field is the likelihood (up to scale)
    from_posterior = likelihood_from_msg(_typed(posterior=[1.0, 1.0, 2.0], likelihood=[]))
    np.testing.assert_allclose(from_posterior.likelihood, [0.25, 0.25, 0.5])
    legacy = likelihood_from_msg(_legacy(effort=[2.0, 6.0, 2.0]))
    np.testing.assert_allclose(legacy.likelihood, [0.2, 0.6, 0.2])
    legacy = likelihood_from_msg(_legacy(position=[1.0, 1.0, 2.0], effort=[]))
    np.testing.assert_allclose(legacy.likelihood, [0.25, 0.25, 0.5])


@pytest.mark.parametrize('make, fields, problem', [
    (_typed, {'likelihood': [1.0, 1.0]}, '3 labels but 2 values'),
    (_typed, {'posterior': [1.0], 'likelihood': []}, '3 labels but 1 values'),
    (_typed, {'likelihood': [0.0, 0.0, 0.0]}, 'zero for every class'),
    (_typed, {'likelihood': [1.0, -1.0, 1.0]}, 'non-negative'),
    (_typed, {'likelihood': [1.0, NAN, 1.0]}, 'finite'),
    (_typed, {'labels': [], 'posterior': [], 'likelihood': []}, 'no values'),
    (_typed, {'labels': ['a', 'a', 'b']}, 'duplicate labels'),
    (_legacy, {'effort': [1.0, 1.0]}, '3 names but 2 values'),
    (_legacy, {'effort': [0.0, 0.0, 0.0]}, 'zero for every class'),
    (_legacy, {'effort': [1.0, float('inf'), 1.0]}, 'finite'),
    (_legacy, {'velocity': [1.0]}, 'velocity'),
])
def test_malformed_likelihoods_name_the_problem(make, fields, problem):
    with pytest.raises(PosteriorError, match=problem):
        likelihood_from_msg(make(**fields))


def test_other_message_types_are_a_type_error():
    from std_msgs.msg import String
    with pytest.raises(TypeError, match='expected semantic_nav_msgs/msg/PlacePosterior'):
        posterior_from_msg(String())
    with pytest.raises(TypeError, match='got String'):
        likelihood_from_msg(String())
    with pytest.raises(PosteriorError, match='velocity'):
        joint_state_to_posterior_msg(_legacy(velocity=[0.0]))


def test_a_bag_without_message_definitions_reads_with_the_registered_one(tmp_path):
    """A rosbag2 that stores no message definitions (sqlite3 before Iron, a recorder that did
    not find the .msg): the replay's typestore supplies PlacePosterior's."""
    import sqlite3

    from rosbags.rosbag2 import StoragePlugin, Writer

    from semantic_nav import bag_messages as bm
    from semantic_nav.replay import convert
    from semantic_nav.replay.bag_source import BagSource
    bag = tmp_path / 'old'
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/place_posterior', PLACE_POSTERIOR_TYPE,
                                     typestore=bm.typestore())
        writer.write(conn, SENT.stamp_ns, bm.serialize(bm.place_posterior(
            SENT.stamp_ns, SENT.frame_id, LABELS, SENT.probabilities, SENT.likelihood,
            'office', 'places365_alexnet')))
    with sqlite3.connect(next(bag.glob('*.db3'))) as db:
        db.execute('DELETE FROM message_definitions')
    with BagSource(bag, {'posterior': '/place_posterior'}) as source:
        assert source.reader.connections[0].msgdef.data == ''
        (role, _, msg), = source.messages(['posterior'])
    assert role == 'posterior' and convert.posterior(msg) == SENT


def test_the_node_replay_converts_recorded_joint_states():
    """``replay --ros`` plays a recorded JointState posterior as a PlacePosterior (raw CDR in);
    one that is no posterior still becomes a PlacePosterior, which the mapper refuses and
    counts, instead of the player failing."""
    from rclpy.serialization import serialize_message

    from semantic_nav.ros.replay_nodes import _posterior_converter
    from semantic_perception.ros.conversions import stamp_to_ns

    def stamp_ns(msg):
        return stamp_to_ns(msg.header.stamp)

    cls, convert = _posterior_converter()
    assert cls is PlacePosteriorMsg
    out = convert(serialize_message(posterior_to_joint_state(SENT)), 'sensor_msgs/msg/JointState')
    assert isinstance(out, PlacePosteriorMsg)
    back = posterior_from_msg(out)
    assert back.labels == LABELS and back.stamp_ns == SENT.stamp_ns
    np.testing.assert_array_equal(back.probabilities, SENT.probabilities)
    np.testing.assert_array_equal(back.likelihood, SENT.likelihood)
    # a robot arm's joint states on the posterior topic: passed on, refused by the reader
    arm = JointState(name=['shoulder', 'elbow'], position=[0.1])     # two names, one value
    out = convert(serialize_message(arm), 'sensor_msgs/msg/JointState')
    with pytest.raises(PosteriorError):
        posterior_from_msg(out)
    # one the conversion itself refuses (velocities): an empty message with the header
    moving = _legacy(velocity=[0.0])
    moving.header.frame_id = 'arm'
    out = convert(serialize_message(moving), 'sensor_msgs/msg/JointState')
    assert isinstance(out, PlacePosteriorMsg) and len(out.labels) == 0
    assert (out.header.frame_id, stamp_ns(out)) == ('arm', SENT.stamp_ns)
    with pytest.raises(PosteriorError):
        posterior_from_msg(out)
