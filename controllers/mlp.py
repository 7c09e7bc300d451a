"""The three-layer perceptron of the paper, eqs. (2)-(6) (Fig. 4).

    ȳ_j = a tanh(b Σ_{i=0..I} w_ji x̄_i),   x̄_0 = 1          (2)  hidden layer
    z̄_k = c Σ_{j=0..J} w_kj ȳ_j,           ȳ_0 = 1          (3)  linear output layer

with the sensitivities

    ∂z̄_k/∂w_kj = c ȳ_j                                               (4)
    ∂z̄_k/∂w_ji = (bc/a) w_kj (a − ȳ_j)(a + ȳ_j) x̄_i                  (5)
    ∂z̄_k/∂x̄_i = Σ_j (bc/a) w_kj (a − ȳ_j)(a + ȳ_j) w_ji             (6)  (the input Jacobian)

Storage: ``W1`` has shape (J, I+1) (row j holds w_j0..w_jI, column 0 multiplies the bias x̄_0 = 1);
``W2`` has shape (K, J+1) (column 0 multiplies ȳ_0 = 1). Weights start uniform in [−init, init]
(the paper: [−0.1, 0.1]) from a passed-in numpy Generator. This module never imports MuJoCo.
"""

from __future__ import annotations

import numpy as np


class MLP:
    """A three-layer perceptron (eqs. (2)-(6)) with tanh hidden units and linear outputs.

    Args:
        n_in: number of inputs I (without the bias).
        n_hidden: number of hidden units J.
        n_out: number of outputs K.
        rng: numpy Generator for the initial weights.
        a, b, c: the activation parameters of eqs. (2) and (3) (the paper: a = b = c = 1).
        init: initial weights are drawn from U[−init, init] (the paper: 0.1).
    """

    def __init__(
        self,
        n_in: int,
        n_hidden: int,
        n_out: int,
        *,
        rng: np.random.Generator,
        a: float = 1.0,
        b: float = 1.0,
        c: float = 1.0,
        init: float = 0.1,
    ) -> None:
        for name, val in (("n_in", n_in), ("n_hidden", n_hidden), ("n_out", n_out)):
            if not isinstance(val, int) or val < 1:
                raise ValueError(f"MLP.{name} must be a positive integer, got {val!r}")
        for name, val in (("a", a), ("b", b), ("c", c)):
            if not (val > 0 and np.isfinite(val)):
                raise ValueError(f"MLP.{name} must be a finite number > 0 (eqs. 2, 3), got {val!r}")
        self.a, self.b, self.c = float(a), float(b), float(c)
        self.W1 = rng.uniform(-init, init, size=(n_hidden, n_in + 1))
        self.W2 = rng.uniform(-init, init, size=(n_out, n_hidden + 1))

    @property
    def shape(self) -> tuple[int, int, int]:
        """(I, J, K): inputs, hidden units, outputs."""
        return self.W1.shape[1] - 1, self.W1.shape[0], self.W2.shape[0]

    # ------------------------------------------------------------------------------------- forward
    def forward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eqs. (2), (3). Returns (z̄, x̄, ȳ) with x̄ = [1, x] and ȳ = [1, hidden outputs]."""
        xbar = np.empty(self.W1.shape[1])
        xbar[0] = 1.0
        xbar[1:] = x
        ybar = np.empty(self.W2.shape[1])
        ybar[0] = 1.0
        ybar[1:] = self.a * np.tanh(self.b * (self.W1 @ xbar))
        z = self.c * (self.W2 @ ybar)
        return z, xbar, ybar

    # -------------------------------------------------------------------------------- sensitivities
    def hidden_slope(self, y: np.ndarray) -> np.ndarray:
        """(b/a)(a − ȳ_j)(a + ȳ_j) for the hidden outputs ȳ_j (any shape, the bias left out): the tanh unit's
        derivative, the common factor of eqs. (5), (6)."""
        return (self.b / self.a) * (self.a - y) * (self.a + y)

    def sensitivity_output(self, ybar: np.ndarray) -> np.ndarray:
        """Eq. (4): ∂z̄_k/∂w_kj = c ȳ_j, shape (J+1,) (the same for every output k; zero for other rows)."""
        return self.c * ybar

    def sensitivity_hidden(self, xbar: np.ndarray, ybar: np.ndarray) -> np.ndarray:
        """Eq. (5): ∂z̄_k/∂w_ji = (bc/a) w_kj (a − ȳ_j)(a + ȳ_j) x̄_i, shape (K, J, I+1)."""
        g = self.c * self.W2[:, 1:] * self.hidden_slope(ybar[1:])  # (K, J)
        return g[:, :, None] * xbar[None, None, :]

    def input_jacobian(self, ybar: np.ndarray) -> np.ndarray:
        """Eq. (6): ∂z̄_k/∂x̄_i for the inputs i = 1..I (the bias left out), shape (K, I)."""
        g = self.c * self.W2[:, 1:] * self.hidden_slope(ybar[1:])  # (K, J)
        return g @ self.W1[:, 1:]

    def gradients(self, gz: np.ndarray, xbar: np.ndarray, ybar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Σ_k gz_k ∂z̄_k/∂W for both layers, from eqs. (4) and (5), without forming the (K, J, I+1) tensor.

        Args:
            gz: (K,) weights of the outputs, e.g. ∂J/∂u_k in eq. (14) or (λ_s − λ°_s) in eq. (20).
        Returns:
            (dW1 of shape (J, I+1), dW2 of shape (K, J+1)).
        """
        dW2 = gz[:, None] * (self.c * ybar)[None, :]  # eq. (4), weighted by gz_k
        back = self.c * (gz @ self.W2[:, 1:]) * self.hidden_slope(ybar[1:])  # (J,), eq. (5) without x̄_i
        dW1 = back[:, None] * xbar[None, :]
        return dW1, dW2

    # -------------------------------------------------------------------------------- persistence
    def copy_weights_from(self, other: MLP) -> None:
        """Duplicate another network's weights (the critic copying the shadow critic, section 3.1.4)."""
        if self.W1.shape != other.W1.shape or self.W2.shape != other.W2.shape:
            raise ValueError(f"cannot copy weights between networks of shapes {other.shape} and {self.shape}")
        np.copyto(self.W1, other.W1)
        np.copyto(self.W2, other.W2)

    def weights_finite(self) -> bool:
        return bool(np.isfinite(self.W1).all() and np.isfinite(self.W2).all())

    def max_abs_weight(self) -> float:
        return float(max(np.abs(self.W1).max(), np.abs(self.W2).max()))
