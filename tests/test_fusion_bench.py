"""The bias-folded forward of benchmarks/bench_fusion.py computes the ensemble's own forward."""

import torch

from prudent.models.ensemble import EnsembleMLP


def test_folded_biases_give_the_ensembles_forward(benchmark_script):
    bench = benchmark_script("bench_fusion")
    torch.manual_seed(0)
    net = EnsembleMLP(3, 5, 4, (7, 6, 7))
    for layer in net.layers:  # biases far from 0, so that a lost or misscaled bias shows
        layer.bias.data.uniform_(-2.0, 2.0)
    x = torch.randn(3, 11, 5)
    folded = bench.fold_biases(net.cast_weights(torch.float32), float(torch.nn.functional.silu(torch.tensor(1.0))))
    assert [tuple(w.shape) for w in folded] == [(3, 6, 8), (3, 8, 7), (3, 7, 8), (3, 8, 4)]
    with torch.no_grad():
        expected = net(x, net.cast_weights(torch.float32))
    assert torch.allclose(bench.folded_forward(x, folded), expected, atol=1e-5)
    # without the constant column's rescaling the next layer's bias would be off by silu(1)
    unscaled = bench.fold_biases(net.cast_weights(torch.float32), 1.0)
    assert not torch.allclose(bench.folded_forward(x, unscaled), expected, atol=1e-2)
