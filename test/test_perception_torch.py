"""PyTorch checkpoints: bare state_dicts, training dicts with ``module.`` keys, Python-2 legacy
pickles, and the refusal of anything that could run code."""

from __future__ import annotations

import collections
import pickle

import numpy as np
import pytest
import torch
from perception_fixtures import save_py2_legacy_checkpoint, small_alexnet_state

from semantic_perception.network import ModelFileError, load_network
from semantic_perception.network.architectures import TorchvisionAlexNet
from semantic_perception.network.torch_io import (
    build_torchvision_alexnet,
    load_state_dict,
    load_torchvision_alexnet,
)


@pytest.fixture(scope='module')
def state():
    return small_alexnet_state(365, seed=4)


@pytest.fixture(scope='module')
def batch():
    return torch.randn(2, 3, 224, 224, generator=torch.Generator().manual_seed(5))


@pytest.fixture(scope='module')
def original(state, batch):
    model = TorchvisionAlexNet(365, (8, 16, 24, 24, 16), 32)
    model.load_state_dict(state)
    with torch.inference_mode():
        return model.eval()(batch)


def _places365_layout(state):
    """Keys as in alexnet_places365.pth.tar: the features wrapped in DataParallel."""
    return collections.OrderedDict(
        (k.replace('features.', 'features.module.', 1), v) for k, v in state.items())


def _check(path, batch, original):
    model = load_torchvision_alexnet(path)
    with torch.inference_mode():
        prob, fc7 = model(batch)
    assert torch.equal(prob, original[0]) and torch.equal(fc7, original[1])


def test_bare_state_dict(tmp_path, state, batch, original):
    path = tmp_path / 'alexnet-owt-7be5be79.pth'
    torch.save(state, path)
    _check(path, batch, original)


def test_places365_training_checkpoint(tmp_path, state, batch, original):
    path = tmp_path / 'alexnet_places365.pth.tar'
    torch.save({'epoch': 90, 'arch': 'alexnet', 'state_dict': _places365_layout(state),
                'best_prec1': 53.17}, path)
    _check(path, batch, original)


def test_module_prefix_in_front(tmp_path, state, batch, original):
    path = tmp_path / 'dp.pth'
    torch.save({'module.' + k: v for k, v in state.items()}, path)
    _check(path, batch, original)


def test_python2_legacy_pickle(tmp_path, state, batch, original):
    path = tmp_path / 'alexnet_places365.pth.tar'
    save_py2_legacy_checkpoint({'epoch': 90, 'arch': 'alexnet',
                                'state_dict': _places365_layout(state), 'best_prec1': 53.17,
                                'note': 'entra\xeene en Python 2'}, path)
    raw = path.read_bytes()
    assert not raw.startswith(b'PK') and b'U\nstate_dict' in raw  # legacy, py2 byte strings
    with pytest.raises(UnicodeDecodeError):  # what a plain Python-3 load does with it
        torch.load(path, weights_only=True)
    _check(path, batch, original)


def test_forward_equals_the_plain_layer_sequence(state, batch, original):
    """The optimised forward (pool before ReLU, in place) equals torchvision's plain order."""
    model = build_torchvision_alexnet(state)
    with torch.inference_mode():
        x = model.avgpool(model.features(batch.clone())).flatten(1)
        for i, layer in enumerate(model.classifier):
            x = layer(x)
            if i == 5:
                fc7 = x.clone()
        prob = torch.softmax(x, dim=1)
    assert torch.equal(prob, original[0]) and torch.equal(fc7, original[1])


def test_load_network_torch_end_to_end(tmp_path, state):
    path = tmp_path / 'alexnet_places365.pth.tar'
    torch.save({'state_dict': _places365_layout(state)}, path)
    model = load_network(path)
    assert model.num_classes == 365 and model.vocabulary == 'places365'
    assert model.spec.channel_order == 'RGB' and model.spec.size == (224, 224)
    out = model.predict([np.zeros((50, 80, 3), np.uint8)])
    assert out.prob.shape == (1, 365) and out.features.shape == (1, 32)


# -- refusals ------------------------------------------------------------------------------
class _Exploit:
    def __reduce__(self):
        import os
        return os.system, ('touch pwned',)


def test_code_in_a_checkpoint_is_never_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / 'evil.pth'
    with path.open('wb') as f:
        pickle.dump({'state_dict': _Exploit()}, f)
    with pytest.raises(ModelFileError, match='refused'):
        load_state_dict(path)
    assert not (tmp_path / 'pwned').exists()


def test_pickled_module_is_refused_with_advice(tmp_path, state):
    model = TorchvisionAlexNet(365, (8, 16, 24, 24, 16), 32)
    path = tmp_path / 'whole_model.pth'
    torch.save(model, path)
    with pytest.raises(ModelFileError, match=r'state_dict\(\)'):
        load_state_dict(path)


@pytest.mark.parametrize('cut', [0.5, 0.99])
def test_truncated_checkpoint(tmp_path, state, cut):
    path = tmp_path / 'full.pth'
    torch.save(state, path)
    data = path.read_bytes()
    bad = tmp_path / 'cut.pth'
    bad.write_bytes(data[:int(len(data) * cut)])
    with pytest.raises(ModelFileError, match=r'cut\.pth: .*(truncated|corrupt|not a)'):
        load_state_dict(bad)


def test_empty_and_missing_files(tmp_path):
    (tmp_path / 'empty.pth').write_bytes(b'')
    with pytest.raises(ModelFileError, match='empty'):
        load_state_dict(tmp_path / 'empty.pth')
    with pytest.raises(ModelFileError, match='not found'):
        load_network(tmp_path / 'absent.pth')


def test_resnet_checkpoint_is_named(state):
    resnet = {'conv1.weight': torch.zeros(64, 3, 7, 7), 'fc.weight': torch.zeros(365, 512),
              'fc.bias': torch.zeros(365)}
    with pytest.raises(ModelFileError, match='looks like a ResNet'):
        build_torchvision_alexnet(resnet)


def test_wrong_shape_and_extra_keys(state):
    bad = dict(state)
    bad['classifier.4.weight'] = torch.zeros(32, 31)
    with pytest.raises(ModelFileError, match=r'classifier\.4\.weight: shape \(32, 31\)'):
        build_torchvision_alexnet(bad)
    extra = dict(state, **{'features.13.weight': torch.zeros(1)})
    with pytest.raises(ModelFileError, match='unexpected entries'):
        build_torchvision_alexnet(extra)


def test_non_tensor_entries_and_nan(tmp_path, state):
    with pytest.raises(ModelFileError, match='not a tensor'):
        path = tmp_path / 'x.pth'
        torch.save({'features.0.weight': [1, 2]}, path)
        load_state_dict(path)
    nan = dict(state)
    nan['features.0.bias'] = torch.full_like(state['features.0.bias'], float('nan'))
    with pytest.raises(ModelFileError, match='NaN'):
        build_torchvision_alexnet(nan)


def test_imagenet_alexnet_with_synset_words(tmp_path):
    """What object_boost loads: a bare 1000-class state_dict and synset_words.txt."""
    path = tmp_path / 'alexnet-owt-7be5be79.pth'
    torch.save(small_alexnet_state(1000, seed=6), path)
    words = tmp_path / 'synset_words.txt'
    words.write_text(''.join(f'n{i:08d} thing {i}, other name\n' for i in range(1000)))
    model = load_network(path, categories=words)
    assert model.num_classes == 1000 and model.vocabulary is None
    assert model.names[:2] == ('n00000000', 'n00000001')
    assert model.categories.descriptions[1] == 'thing 1, other name'
    crops = [np.full((40, 30, 3), v, np.uint8) for v in (0, 128, 255)]
    out = model.predict(crops, 'center_crop', batch_size=2)
    assert out.prob.shape == (3, 1000) and np.allclose(out.prob.sum(1), 1, atol=1e-5)


def test_precision_auto_resolves_to_native_bfloat16_or_float32(monkeypatch):
    from semantic_perception.network import model as model_module
    monkeypatch.setattr(model_module, 'native_bfloat16', lambda: True)
    assert model_module.resolve_precision('auto', 'cpu') == 'bfloat16'
    assert model_module.resolve_precision('auto', 'cuda') == 'float32'
    monkeypatch.setattr(model_module, 'native_bfloat16', lambda: False)
    assert model_module.resolve_precision('auto', 'cpu') == 'float32'
    assert model_module.resolve_precision('float32', 'cpu') == 'float32'
    with pytest.raises(ValueError, match='precision must be one of'):
        model_module.resolve_precision('float16')


def test_native_bfloat16_reads_the_cpu_flags(tmp_path):
    from semantic_perception.network.model import native_bfloat16
    amx = tmp_path / 'amx'
    amx.write_text('processor : 0\nflags : fpu avx512f amx_bf16 amx_tile\n')
    old = tmp_path / 'old'
    old.write_text('processor : 0\nflags : fpu sse4_2 avx2\n')
    arm = tmp_path / 'arm'
    arm.write_text('processor : 0\nFeatures : fp asimd bf16\n')
    assert native_bfloat16(str(old)) is False
    assert native_bfloat16(str(arm)) is False         # no x86 flags line: float32
    assert native_bfloat16(str(tmp_path / 'missing')) is False
    assert native_bfloat16(str(amx)) is bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
