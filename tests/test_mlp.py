"""The perceptron of eqs. (2)-(6) against torch autograd."""

import numpy as np
import pytest
import torch
from wmr_sim.controllers.mlp import MLP


def _torch_forward(W1, W2, x, a, b, c):
    xbar = torch.cat([torch.ones(1, dtype=torch.float64), x])
    y = a * torch.tanh(b * (W1 @ xbar))
    ybar = torch.cat([torch.ones(1, dtype=torch.float64), y])
    return c * (W2 @ ybar)


@pytest.mark.parametrize("abc", [(1.0, 1.0, 1.0), (1.7, 0.6, 2.5)])
def test_sensitivities_and_jacobian_match_autograd(abc):
    a, b, c = abc
    rng = np.random.default_rng(3)
    net = MLP(4, 7, 3, rng=rng, a=a, b=b, c=c, init=0.8)  # large weights: tanh well away from linear
    x = rng.normal(size=4)
    z, xbar, ybar = net.forward(x)

    W1 = torch.tensor(net.W1, requires_grad=True)
    W2 = torch.tensor(net.W2, requires_grad=True)
    xt = torch.tensor(x, requires_grad=True)
    zt = _torch_forward(W1, W2, xt, a, b, c)
    np.testing.assert_allclose(z, zt.detach().numpy(), rtol=1e-13, atol=1e-14)

    S_hidden = net.sensitivity_hidden(xbar, ybar)  # eq. (5), (K, J, I+1)
    S_out = net.sensitivity_output(ybar)  # eq. (4), (J+1,)
    J_in = net.input_jacobian(ybar)  # eq. (6), (K, I)
    for k in range(3):
        g1, g2, gx = torch.autograd.grad(zt[k], (W1, W2, xt), retain_graph=True)
        np.testing.assert_allclose(S_hidden[k], g1.numpy(), rtol=1e-12, atol=1e-14)
        expected_out = np.zeros_like(net.W2)
        expected_out[k] = S_out  # ∂z_k/∂w_kj = c ȳ_j, zero for other outputs' rows
        np.testing.assert_allclose(expected_out, g2.numpy(), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(J_in[k], gx.numpy(), rtol=1e-12, atol=1e-14)


def test_weighted_gradients_equal_sum_of_sensitivities():
    rng = np.random.default_rng(5)
    net = MLP(4, 6, 2, rng=rng, init=0.5)
    x = rng.normal(size=4)
    _, xbar, ybar = net.forward(x)
    gz = np.array([0.3, -1.2])
    dW1, dW2 = net.gradients(gz, xbar, ybar)
    S = net.sensitivity_hidden(xbar, ybar)
    np.testing.assert_allclose(dW1, np.tensordot(gz, S, axes=1), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dW2, np.outer(gz, net.sensitivity_output(ybar)), rtol=1e-13)


def test_initial_weights_uniform_in_range_and_seeded():
    n1 = MLP(4, 10, 2, rng=np.random.default_rng(0))
    n2 = MLP(4, 10, 2, rng=np.random.default_rng(0))
    assert np.array_equal(n1.W1, n2.W1) and np.array_equal(n1.W2, n2.W2)
    assert n1.W1.shape == (10, 5) and n1.W2.shape == (2, 11)
    assert np.abs(n1.W1).max() <= 0.1 and np.abs(n1.W2).max() <= 0.1
    assert np.abs(n1.W1).max() > 0.05  # actually spread over the range, not all zero


def test_bad_shapes_and_parameters_raise():
    with pytest.raises(ValueError, match="n_hidden"):
        MLP(4, 0, 2, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="MLP.a"):
        MLP(4, 3, 2, rng=np.random.default_rng(0), a=-1.0)
    a = MLP(4, 3, 2, rng=np.random.default_rng(0))
    b = MLP(4, 5, 2, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="cannot copy"):
        a.copy_weights_from(b)
