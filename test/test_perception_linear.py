"""architectures.Linear: oneDNN's product for batches, torch's for single images and autograd;
the same values either way."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from perception_fixtures import reference_caffe_forward, small_caffenet

from semantic_perception.network import architectures
from semantic_perception.network.architectures import (
    ONEDNN_LINEAR_MIN_ROWS,
    Linear,
    build_caffe_chain,
)

needs_onednn = pytest.mark.skipif(not Linear._onednn,
                                  reason='this torch build has no oneDNN linear')


@pytest.fixture
def calls(monkeypatch):
    """Counts the calls of oneDNN's product (the real operation underneath)."""
    count = {'n': 0}
    real = torch.ops.mkldnn._linear_pointwise

    def counted(*args):
        count['n'] += 1
        return real(*args)

    monkeypatch.setattr(torch.ops.mkldnn, '_linear_pointwise', counted)
    return count


@needs_onednn
@pytest.mark.parametrize('bias', [True, False])
@pytest.mark.parametrize('rows', [1, ONEDNN_LINEAR_MIN_ROWS - 1, ONEDNN_LINEAR_MIN_ROWS, 100])
def test_batches_take_onednn_and_equal_torch(calls, rows, bias):
    torch.manual_seed(rows)
    layer = Linear(1024, 300, bias=bias)
    x = torch.randn(rows, 1024)
    with torch.inference_mode():
        out = layer(x)
    torch.testing.assert_close(out, F.linear(x, layer.weight, layer.bias), rtol=1e-5,
                               atol=1e-5)
    assert calls['n'] == (rows >= ONEDNN_LINEAR_MIN_ROWS)


@needs_onednn
def test_autograd_and_other_dtypes_take_torch(calls):
    layer = Linear(64, 16)
    x = torch.randn(32, 64)
    out = layer(x)                         # grad enabled: differentiable
    out.sum().backward()
    assert layer.weight.grad is not None
    with torch.inference_mode():
        layer.to(torch.float64)(x.double())
    assert calls['n'] == 0


@needs_onednn
def test_wrong_input_width_is_torchs_error_and_keeps_onednn():
    layer = Linear(64, 16)
    with torch.inference_mode(), pytest.raises(RuntimeError, match='shapes cannot be multiplied'):
        layer(torch.randn(ONEDNN_LINEAR_MIN_ROWS, 65))
    assert Linear._onednn is True


@needs_onednn
def test_a_build_without_the_kernel_falls_back_for_good(monkeypatch):
    def refuse(*args):
        raise NotImplementedError("Could not run 'mkldnn::_linear_pointwise' on 'CPU'")

    monkeypatch.setattr(torch.ops.mkldnn, '_linear_pointwise', refuse)
    monkeypatch.setattr(Linear, '_onednn', True)
    layer = Linear(64, 16)
    x = torch.randn(ONEDNN_LINEAR_MIN_ROWS, 64)
    with torch.inference_mode():
        torch.testing.assert_close(layer(x), F.linear(x, layer.weight, layer.bias))
    assert Linear._onednn is False


@needs_onednn
def test_caffe_batch_matches_the_reference_through_onednn(calls):
    net = small_caffenet(seed=4)
    chain = build_caffe_chain(net)
    assert all(type(m) is architectures.Linear for m in chain.body
               if isinstance(m, torch.nn.Linear))
    x = torch.randn(ONEDNN_LINEAR_MIN_ROWS + 2, *net.input_shape[1:]) * 20
    with torch.inference_mode():
        prob, fc7 = chain(x)
        ref_prob, ref_fc7 = reference_caffe_forward(net, x)
    torch.testing.assert_close(prob, ref_prob, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(fc7, ref_fc7, rtol=1e-4, atol=1e-4)
    assert Linear._onednn and calls['n'] == 3  # fc6, fc7, fc8
