"""Caffe files: the .proto subset, every layer/shape/packing encoding, prototxt, mean files,
and the network built from them (exact round trips, an independent reference, clear errors)."""

from __future__ import annotations

import threading
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pytest
import torch
from perception_fixtures import reference_caffe_forward, small_caffenet

from semantic_perception.network import ModelFileError, caffe_io, load_network
from semantic_perception.network.architectures import CaffeLRN, build_caffe_chain
from semantic_perception.network.caffe_io import CaffeLayer
from semantic_perception.network.proto_subset import (
    ProtoSyntaxError,
    build_messages,
    caffe_messages,
)


@pytest.fixture(scope='module')
def net():
    return small_caffenet(205, seed=1)


@pytest.fixture(scope='module')
def batch():
    return torch.from_numpy(np.random.default_rng(2).normal(0, 60, (3, 3, 227, 227))
                            .astype(np.float32))


@pytest.fixture(scope='module')
def original(net, batch):
    with torch.inference_mode():
        return build_caffe_chain(net)(batch)


def test_proto_subset_field_numbers_match_caffe():
    m = caffe_messages()
    fields = {f.name: f.number for f in m.NetParameter.DESCRIPTOR.fields}
    assert fields == {'name': 1, 'input': 3, 'input_shape': 8, 'input_dim': 4, 'layer': 100,
                      'layers': 2}
    blob = {f.name: f.number for f in m.BlobProto.DESCRIPTOR.fields}
    assert blob['data'] == 5 and blob['shape'] == 7 and blob['num'] == 1 and blob['width'] == 4
    v1 = m.V1LayerParameter
    assert v1.LayerType.Value('CONVOLUTION') == 4 and v1.LayerType.Value('INNER_PRODUCT') == 14
    v1_fields = {f.name: f.number for f in v1.DESCRIPTOR.fields}
    assert v1_fields['blobs'] == 6 and v1_fields['layer'] == 1 and v1_fields['name'] == 4
    v0 = {f.name: f.number for f in m.V0LayerParameter.DESCRIPTOR.fields}
    assert v0['blobs'] == 50 and v0['kernelsize'] == 8 and v0['group'] == 9
    assert m.LRNParameter().alpha == 1.0 and m.LRNParameter().beta == 0.75  # Caffe defaults


def test_proto_subset_rejects_unsupported_syntax():
    with pytest.raises(ProtoSyntaxError, match='proto2'):
        build_messages('syntax = "proto3";')
    with pytest.raises(ProtoSyntaxError, match='unknown type'):
        build_messages('syntax = "proto2"; package x; message A { optional B b = 1; }')
    with pytest.raises(ProtoSyntaxError, match='unsupported'):
        build_messages('syntax = "proto2"; package x; service S {}')


@pytest.mark.parametrize('encoding', caffe_io.ENCODINGS)
@pytest.mark.parametrize('shape_encoding', caffe_io.SHAPE_ENCODINGS)
@pytest.mark.parametrize('packed', [True, False])
def test_caffemodel_round_trip_is_exact(tmp_path, net, batch, original, encoding,
                                        shape_encoding, packed):
    path = tmp_path / 'net.caffemodel'
    caffe_io.write_caffemodel(net, path, encoding, shape_encoding, packed)
    back = caffe_io.read_caffemodel(path)
    assert back.encoding == encoding
    for a, b in zip(net.layers, list(back.layers)):
        assert (a.name, a.type) == (b.name, b.type)
        for x, y in zip(a.blobs, b.blobs):
            assert np.array_equal(x.reshape(-1), y.reshape(-1))
    with torch.inference_mode():
        prob, fc7 = build_caffe_chain(back)(batch)
    assert torch.equal(prob, original[0]) and torch.equal(fc7, original[1])


def test_packed_and_unpacked_files_differ_on_the_wire(net):
    packed = caffe_io.caffenet_to_bytes(net, packed=True)
    unpacked = caffe_io.caffenet_to_bytes(net, packed=False)
    assert len(unpacked) > len(packed)


def test_network_matches_an_independent_reference(net, batch, original):
    prob, fc7 = reference_caffe_forward(net, batch)
    torch.testing.assert_close(original[0], prob, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(original[1], fc7, rtol=1e-4, atol=1e-4)
    assert original[0].shape == (3, 205) and original[1].shape == (3, 32)
    assert torch.all(original[1] >= 0)  # fc7 after ReLU
    # not degenerate: the random network does not put all mass on one class
    assert float(original[0].max()) < 0.99


def test_lrn_before_pool_order_is_kept(batch):
    alex = small_caffenet(10, seed=3, lrn_before_pool=True)
    order = [la.type for la in alex.layers[:4]]
    assert order == ['Convolution', 'ReLU', 'LRN', 'Pooling']
    with torch.inference_mode():
        prob, fc7 = build_caffe_chain(alex)(batch)
    ref_prob, ref_fc7 = reference_caffe_forward(alex, batch)
    torch.testing.assert_close(prob, ref_prob, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize('size, alpha, beta, k', [(5, 1e-4, 0.75, 1.0), (3, 1e-2, 0.5, 2.0),
                                                   (1, 1e-3, 0.75, 1.0)])
@pytest.mark.parametrize('channels_last', [False, True])
def test_caffe_lrn_matches_torch(size, alpha, beta, k, channels_last):
    x = torch.randn(2, 12, 9, 9) * 30
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    lrn = CaffeLRN(size, alpha, beta, k)
    ours = lrn(x)
    torch.testing.assert_close(ours, torch.nn.LocalResponseNorm(size, alpha, beta, k)(x))
    assert ours.is_contiguous(memory_format=torch.channels_last) == channels_last
    assert torch.equal(lrn(x), ours)  # the cached window gives the same result again


def test_prototxt_supplies_structure_for_weights_only_files(tmp_path, net, batch, original):
    deploy = tmp_path / 'deploy.prototxt'
    caffe_io.write_prototxt(net, deploy)
    # a weight file whose layers carry names and blobs but no parameters or input size
    bare = replace(net, input_shape=None, layers=tuple(
        replace(la, params=MappingProxyType(dict(la.params))) for la in net.layers))
    msg = caffe_io.caffenet_to_message(bare)
    for layer in msg.layer:
        for field in ('convolution_param', 'pooling_param', 'lrn_param', 'inner_product_param'):
            layer.ClearField(field)
    weights = tmp_path / 'weights.caffemodel'
    weights.write_bytes(msg.SerializeToString())
    with pytest.raises(ModelFileError, match='input size is not declared'):
        build_caffe_chain(caffe_io.read_caffemodel(weights))
    merged = caffe_io.attach_weights(caffe_io.read_prototxt(deploy),
                                     caffe_io.read_caffemodel(weights))
    with torch.inference_mode():
        prob, fc7 = build_caffe_chain(merged)(batch)
    assert torch.equal(prob, original[0]) and torch.equal(fc7, original[1])


def test_prototxt_with_unknown_fields_and_v1_enums_parses():
    text = '''
    name: "CaffeNet"
    input: "data"
    input_dim: 10 input_dim: 3 input_dim: 227 input_dim: 227
    layers { name: "conv1" type: CONVOLUTION bottom: "data" top: "conv1"
      blobs_lr: 1 weight_decay: 1
      convolution_param { num_output: 96 kernel_size: 11 stride: 4
        weight_filler { type: "gaussian" std: 0.01 } } }
    layers { name: "loss" type: SOFTMAX_LOSS bottom: "conv1" top: "loss"
      include { phase: TRAIN } }
    '''
    parsed = caffe_io.parse_prototxt(text, 'deploy.prototxt')
    assert parsed.encoding == 'v1' and parsed.input_shape == (10, 3, 227, 227)
    assert [la.name for la in parsed.layers] == ['conv1']  # TRAIN-only layer dropped
    assert parsed.layers[0].params['kernel'] == (11, 11)
    assert parsed.layers[0].params['stride'] == (4, 4)


def test_v0_padding_layers_are_folded_into_the_convolution(tmp_path, net, batch, original):
    layers = []
    for layer in net.layers:
        if layer.name == 'conv2':  # old files padded with a separate layer
            pad = CaffeLayer('pad2', 'padding', layer.bottoms, ('pad2',),
                             MappingProxyType({'pad': layer.params['pad'][0]}))
            conv = replace(layer, bottoms=('pad2',),
                           params=MappingProxyType(dict(layer.params, pad=(0, 0))))
            layers.extend([pad, conv])
        else:
            layers.append(layer)
    path = tmp_path / 'v0.caffemodel'
    caffe_io.write_caffemodel(replace(net, layers=tuple(layers)), path, 'v0', 'legacy')
    back = caffe_io.read_caffemodel(path)
    assert 'padding' not in [la.type for la in back.layers]
    assert back.layer('conv2').params['pad'] == (2, 2)
    with torch.inference_mode():
        prob, _ = build_caffe_chain(back)(batch)
    assert torch.equal(prob, original[0])


@pytest.mark.parametrize('shape_encoding', caffe_io.SHAPE_ENCODINGS)
def test_mean_binaryproto_round_trip(tmp_path, shape_encoding):
    mean = np.random.default_rng(0).uniform(90, 130, (3, 256, 256)).astype(np.float32)
    path = tmp_path / 'mean.binaryproto'
    caffe_io.write_binaryproto(mean, path, shape_encoding)
    assert np.array_equal(caffe_io.read_mean_binaryproto(path), mean)


def test_load_network_with_mean_file_modes(tmp_path, net):
    weights = tmp_path / 'places205.caffemodel'
    caffe_io.write_caffemodel(net, weights)
    mean = np.stack([np.full((256, 256), v, np.float32) for v in (100, 110, 120)])
    mean[:, 0, 0] = 0  # outside the central crop
    caffe_io.write_binaryproto(mean, tmp_path / 'mean.binaryproto')
    per_channel = load_network(weights, mean=tmp_path / 'mean.binaryproto')
    assert per_channel.spec.mean.shape == (3,)
    np.testing.assert_allclose(per_channel.spec.mean, mean.reshape(3, -1).mean(1), rtol=1e-6)
    image = load_network(weights, mean=tmp_path / 'mean.binaryproto', mean_mode='image')
    assert image.spec.mean.shape == (3, 227, 227)
    assert np.array_equal(image.spec.mean[:, 0, 0], [100, 110, 120])  # central crop


def test_load_network_caffe_end_to_end(tmp_path, net, batch, original):
    weights = tmp_path / 'places205CNN_iter_300000.caffemodel'
    caffe_io.write_caffemodel(net, weights, 'v1', 'legacy')
    model = load_network(weights)
    assert model.num_classes == 205 and model.feature_dim == 32
    assert model.vocabulary == 'places205' and model.categories.names[0] == 'abbey'
    assert model.spec.channel_order == 'BGR'
    prob, fc7 = model.forward(batch)
    # the model runs channels-last: compare with the original module in the same layout
    reference = build_caffe_chain(net).to(memory_format=torch.channels_last)
    with torch.inference_mode():
        ref_prob, ref_fc7 = reference(batch.contiguous(memory_format=torch.channels_last))
    assert torch.equal(prob, ref_prob) and torch.equal(fc7, ref_fc7)
    torch.testing.assert_close(prob, original[0], rtol=1e-4, atol=1e-7)


# -- bad files -----------------------------------------------------------------------------
def test_truncated_caffemodel_is_refused(tmp_path, net):
    data = caffe_io.caffenet_to_bytes(net)
    path = tmp_path / 'cut.caffemodel'
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(ModelFileError, match=r'cut\.caffemodel: .*(truncated|needs)'):
        build_caffe_chain(caffe_io.read_caffemodel(path))


@pytest.mark.parametrize('content, match', [
    (b'', 'empty'),
    (b'this is not a protobuf at all \xff\xfe', 'not a valid .caffemodel|no layers'),
])
def test_garbage_caffemodel_is_refused(tmp_path, content, match):
    path = tmp_path / 'bad.caffemodel'
    path.write_bytes(content)
    with pytest.raises(ModelFileError, match=match):
        load_network(path)


def test_missing_weights_for_a_prototxt_layer(tmp_path, net):
    deploy = tmp_path / 'deploy.prototxt'
    caffe_io.write_prototxt(net, deploy)
    weights = replace(net, layers=tuple(la for la in net.layers if la.name != 'fc7'))
    path = tmp_path / 'w.caffemodel'
    path.write_bytes(caffe_io.caffenet_to_bytes(weights))
    with pytest.raises(ModelFileError, match="w.caffemodel: no weights for layer 'fc7'"):
        load_network(path, prototxt=deploy)


def test_wrong_blob_shape_names_the_layer(net):
    layers = list(net.layers)
    i = next(k for k, la in enumerate(layers) if la.name == 'conv3')
    w, b = layers[i].blobs
    layers[i] = replace(layers[i], blobs=(w[:, :-1], b))
    with pytest.raises(ModelFileError, match="layer 'conv3' blob 0: shape"):
        build_caffe_chain(replace(net, layers=tuple(layers)))


def test_wrong_input_size_is_explained(net):
    with pytest.raises(ModelFileError, match="'fc6' expects 576 inputs"):
        build_caffe_chain(net, input_size=(260, 260))


def test_unsupported_layer_type_is_named(net):
    layers = list(net.layers)
    layers.insert(3, CaffeLayer('bn1', 'BatchNorm', ('pool1',), ('pool1',)))
    with pytest.raises(ModelFileError, match="'bn1': type 'BatchNorm' is not supported"):
        build_caffe_chain(replace(net, layers=tuple(layers)))


def test_nan_weights_are_refused(tmp_path, net):
    layers = list(net.layers)
    w, b = layers[0].blobs
    w = w.copy()
    w[0, 0, 0, 0] = np.nan
    layers[0] = replace(layers[0], blobs=(w, b))
    path = tmp_path / 'nan.caffemodel'
    caffe_io.write_caffemodel(replace(net, layers=tuple(layers)), path)
    with pytest.raises(ModelFileError, match="'conv1' blob 0: contains NaN"):
        caffe_io.read_caffemodel(path)


def test_category_count_mismatch_names_both_files(tmp_path, net):
    weights = tmp_path / 'w.caffemodel'
    caffe_io.write_caffemodel(net, weights)
    cats = tmp_path / 'cats.txt'
    cats.write_text('kitchen\noffice\n')
    with pytest.raises(ModelFileError, match=r'cats.txt: 2 categories but the network .*205'):
        load_network(weights, categories=cats)


def test_conv_relu_pairs_run_fused_and_exact():
    from semantic_perception.network.architectures import Conv2dReLU
    conv = torch.nn.Conv2d(8, 16, 3, padding=1, groups=2)
    fused = Conv2dReLU.from_conv(conv)
    x = (torch.randn(2, 8, 11, 11) * 5).contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        assert torch.equal(fused(x), torch.relu(conv(x)))
        assert torch.equal(fused(x[:1]), torch.relu(conv(x[:1])))   # a second input shape
        packed = fused.__dict__.get('_packed_weights', {})
        assert len(packed) == 2 or not packed       # one prepacked weight per input shape
        # a changed weight is packed again, not served stale
        fused.weight.mul_(-1)
        conv.weight = fused.weight
        assert torch.equal(fused(x), torch.relu(conv(x)))
    # a new weight tensor (load_state_dict(assign=True)) is packed again, even where it
    # reuses the freed address of the last one; an edit through .data after clear_packed
    for k in range(20):
        state = {'weight': torch.randn_like(conv.weight), 'bias': conv.bias.detach().clone()}
        fused.load_state_dict(state, assign=True)
        conv.weight = fused.weight
        with torch.inference_mode():
            assert torch.equal(fused(x), torch.relu(conv(x))), k
    fused.weight.data.mul_(0.5)
    fused.clear_packed()
    with torch.inference_mode():
        assert torch.equal(fused(x), torch.relu(conv(x)))
    # copies and pickles leave the derived oneDNN tensors behind
    import copy
    import io
    twin = copy.deepcopy(fused)
    torch.save(fused, io.BytesIO())
    with torch.inference_mode():
        assert torch.equal(twin(x), fused(x))
    # with gradients wanted it is the two-step form (the fused operation has no autograd)
    xg = x.clone().requires_grad_(True)
    fused(xg).sum().backward()
    assert xg.grad is not None and xg.grad.shape == x.shape


def test_chain_fuses_conv_relu_and_keeps_the_feature_blob(net, batch):
    from semantic_perception.network.architectures import Conv2dReLU
    chain = build_caffe_chain(net)
    assert sum(isinstance(m, Conv2dReLU) for m in chain.body) == 5
    assert chain.names[chain.feature_after] == 'relu7'
    # blob conv5 is the output of the in-place relu5 (Caffe): the fused layer's output
    conv5 = build_caffe_chain(net, feature_blob='conv5')
    assert isinstance(conv5.body[conv5.feature_after], Conv2dReLU)
    with torch.inference_mode():
        x = batch.contiguous(memory_format=torch.channels_last)
        prob, feature = conv5(x)
        assert feature.shape[1:] == (16, 13, 13) and feature.min() >= 0
        torch.testing.assert_close(prob, chain(x)[0])


def test_single_image_light_layers_run_on_one_thread_and_restore_the_count(net, batch):
    """The light layers of a one-image pass run with one thread (the heavy ones with all);
    the result equals the all-threads pass to float rounding, the thread count is restored,
    and no other thread sees the one-thread setting."""
    from semantic_perception.network import architectures as arch
    from semantic_perception.network.threads import local_threads_supported
    if not local_threads_supported():
        pytest.skip("torch's OpenMP runtime is not reachable: light layers are not split")
    chain = build_caffe_chain(net).eval()
    seen = []

    fresh = []

    def record(module, args):
        seen.append((arch.is_heavy(module), torch.get_num_threads()))
        if not fresh and not arch.is_heavy(module) and torch.get_num_threads() == 1:
            # a thread starting its torch work during a light layer keeps the default
            out = []
            t = threading.Thread(target=lambda: out.append(torch.get_num_threads()))
            t.start()
            t.join(30)
            fresh.extend(out)
    hooks = [m.register_forward_pre_hook(record) for m in chain.body]
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        x = batch[:1].contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            prob, feature = chain(x)
            light = {threads for heavy, threads in seen if not heavy}
            heavy = {threads for heavy, threads in seen if heavy}
            assert light == {1} and heavy == {2}
            assert torch.get_num_threads() == 2 and fresh == [2]
            arch.LightOnOneThread.enabled = False
            try:
                seen.clear()
                ref_prob, ref_feature = chain(x)
                assert {threads for _, threads in seen} == {2}
            finally:
                arch.LightOnOneThread.enabled = True
            seen.clear()
            chain(batch.contiguous(memory_format=torch.channels_last))   # a batch: all threads
            assert {threads for _, threads in seen} == {2}
    finally:
        for h in hooks:
            h.remove()
        torch.set_num_threads(before)
    torch.testing.assert_close(prob, ref_prob, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(feature, ref_feature, rtol=1e-5, atol=1e-6)
