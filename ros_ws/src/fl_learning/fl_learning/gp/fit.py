"""Hyperparameters by maximising the log marginal likelihood (type-II maximum likelihood).

Per joint j, on N samples (X, y) with θ = (log ℓ, log σ_f², log σ_n²) and
K_y = σ_f² exp(-½ |(x_i - x_k) / ℓ|²) + (σ_n² + jitter σ_f²) I (Rasmussen & Williams, eq. 5.8–5.9)::

    log p(y | X, θ) = -½ yᵀ K_y⁻¹ y - ½ log|K_y| - ½ N log 2π
    ∂/∂θ_p log p = ½ tr((α αᵀ - K_y⁻¹) ∂K_y/∂θ_p),   α = K_y⁻¹ y

with ∂K_y/∂log ℓ_d = K ∘ (x_d - x_dᵀ)² / ℓ_d², ∂K_y/∂log σ_f² = K + jitter σ_f² I,
∂K_y/∂log σ_n² = σ_n² I. L-BFGS-B (scipy) maximises it per joint within bounds on the
log-parameters, from the given initial values or, if none, from data-driven ones. O(N³) per
evaluation (LAPACK: Cholesky factor, then K_y⁻¹ from it, N³/3 + 2N³/3 flops): run it off the
control path (:func:`fit_hyperparameters` is a pure function).
"""

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from scipy.linalg import LinAlgError, lapack

from .hyperparameters import DEFAULT_LENGTH_SCALE, Hyperparameters

_LOG_2PI = np.log(2.0 * np.pi)
#: Floor of a joint's output second moment [output units²] used to scale the variance bounds.
_MIN_SECOND_MOMENT = 1e-12


@dataclass(frozen=True)
class FitConfig:
    """Bounds and budget of the fit.

    :param length_scale_bounds: ℓ range [normalised input units].
    :param signal_variance_bounds: σ_f² range relative to the joint's mean(y²).
    :param noise_variance_bounds: σ_n² range relative to the joint's mean(y²); the lower bound
        also keeps the sparse model's updates well conditioned.
    :param max_iterations: L-BFGS-B iterations per joint.
    :param relative_tolerance: L-BFGS-B stops when the objective, -log p / N, improves by less
        than this relative amount in one iteration (scipy's ``ftol``).
    :param gradient_tolerance: ... or when every projected gradient entry of -log p / N is
        below this (scipy's ``gtol``). With these two at 1e-6 and 1e-4 a 300-sample fit on the
        paper's task took 2.5x fewer iterations than at scipy's defaults (2.2e-9, 1e-5), for a
        log-likelihood 2 nats (of 13,000) lower and the same held-out error.
    :param jitter: added to K_y's diagonal, relative to σ_f².
    """

    length_scale_bounds: Tuple[float, float] = (1e-2, 1e2)
    signal_variance_bounds: Tuple[float, float] = (1e-4, 1e2)
    noise_variance_bounds: Tuple[float, float] = (1e-6, 1.0)
    max_iterations: int = 200
    relative_tolerance: float = 1e-6
    gradient_tolerance: float = 1e-4
    jitter: float = 1e-10

    def __post_init__(self) -> None:
        for name in ('length_scale_bounds', 'signal_variance_bounds', 'noise_variance_bounds'):
            low, high = getattr(self, name)
            if not 0.0 < low < high < np.inf:
                raise ValueError(f'{name} must satisfy 0 < low < high < inf, got {(low, high)}')
            object.__setattr__(self, name, (float(low), float(high)))
        if self.max_iterations < 1:
            raise ValueError(f'max_iterations must be >= 1, got {self.max_iterations}')
        for name in ('relative_tolerance', 'gradient_tolerance'):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f'{name} must be in (0, 1), got {getattr(self, name)}')
        if not self.jitter >= 0.0:
            raise ValueError(f'jitter must be >= 0, got {self.jitter}')


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_hyperparameters`, per joint where an array.

    :param hyperparameters: the fitted values (the initial ones for a joint whose fit failed).
    :param log_marginal_likelihood: at the result, (n_out,).
    :param initial_log_marginal_likelihood: at the start, (n_out,).
    :param iterations: L-BFGS-B iterations, (n_out,).
    :param converged: L-BFGS-B reported convergence, (n_out,).
    :param messages: the optimiser's messages.
    """

    hyperparameters: Hyperparameters
    log_marginal_likelihood: np.ndarray
    initial_log_marginal_likelihood: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    messages: Tuple[str, ...]


def log_marginal_likelihood(theta: np.ndarray, inputs: np.ndarray, targets: np.ndarray,
                            jitter: float = 1e-10) -> Tuple[float, np.ndarray]:
    """log p(y | X, θ) and its gradient w.r.t. θ = (log ℓ (d), log σ_f², log σ_n²), one joint.

    :param theta: (d + 2,) log-parameters.
    :param inputs: X (N, d), normalised.
    :param targets: y (N,).
    :raises LinAlgError: if K_y is not numerically positive definite.
    """
    length_scales = np.exp(theta[:-2])
    signal, noise = np.exp(theta[-2]), np.exp(theta[-1])
    count = len(inputs)
    scaled = inputs / length_scales
    norms = np.einsum('nd,nd->n', scaled, scaled)
    exponent = scaled @ scaled.T                       # -½ |x_i - x_k|² / ℓ², built in place
    exponent *= -2.0
    exponent += norms[:, None]
    exponent += norms[None, :]
    np.maximum(exponent, 0.0, out=exponent)
    np.fill_diagonal(exponent, 0.0)
    exponent *= -0.5
    kernel = np.exp(exponent, out=exponent)
    kernel *= signal
    diagonal = noise + jitter * signal
    gram = kernel.copy()
    gram.flat[::count + 1] += diagonal
    factor, info = lapack.dpotrf(gram, lower=1, clean=0, overwrite_a=1)
    if info != 0:
        raise LinAlgError(f'K_y is not positive definite (potrf info {info})')
    alpha = lapack.dpotrs(factor, targets, lower=1)[0]
    value = (-0.5 * targets @ alpha - np.log(np.diagonal(factor)).sum()
             - 0.5 * count * _LOG_2PI)
    inverse = lapack.dpotri(factor, lower=1, overwrite_c=1)[0]     # lower triangle of K_y⁻¹
    inner = np.tril(inverse, -1)
    inner += inner.T
    inner.flat[::count + 1] = np.diagonal(inverse)
    np.subtract(np.outer(alpha, alpha), inner, out=inner)            # α αᵀ - K_y⁻¹
    trace = np.trace(inner)
    weighted = np.multiply(inner, kernel, out=inner)
    row_sums = weighted.sum(axis=1)
    gradient = np.empty_like(theta)
    gradient[:-2] = scaled.T**2 @ row_sums - np.einsum('nd,nd->d', scaled, weighted @ scaled)
    gradient[-2] = 0.5 * (row_sums.sum() + jitter * signal * trace)
    gradient[-1] = 0.5 * noise * trace
    return float(value), gradient


def fit_hyperparameters(inputs: np.ndarray, targets: np.ndarray,
                        initial: Optional[Hyperparameters] = None,
                        config: FitConfig = FitConfig()) -> FitResult:
    """Maximise each joint's log marginal likelihood on (X, Y); deterministic, never NaN.

    :param inputs: X (N, d), normalised.
    :param targets: Y (N, n_out).
    :param initial: start values; None starts from ℓ = 1, σ_f² = mean(y²), σ_n² = 1 % of it.
        Start values are clipped into the bounds.
    :return: a :class:`FitResult`; a joint whose fit fails keeps its start values.
    """
    inputs = np.asarray(inputs, dtype=float)
    targets = np.asarray(targets, dtype=float)
    if inputs.ndim != 2 or targets.ndim != 2 or len(inputs) != len(targets) or len(inputs) < 2:
        raise ValueError(f'need X (N, d) and Y (N, n_out) with N >= 2, got {inputs.shape} and '
                         f'{targets.shape}')
    if not (np.isfinite(inputs).all() and np.isfinite(targets).all()):
        raise ValueError('X and Y must be finite')
    n_out, d = targets.shape[1], inputs.shape[1]
    second_moment = np.maximum(np.mean(targets**2, axis=0), _MIN_SECOND_MOMENT)
    if initial is None:
        initial = Hyperparameters(np.full((n_out, d), DEFAULT_LENGTH_SCALE), second_moment,
                                  1e-2 * second_moment)
    if (initial.n_out, initial.dim) != (n_out, d):
        raise ValueError(f'initial hyperparameters are for {initial.n_out} outputs on R^'
                         f'{initial.dim}, data has {n_out} outputs on R^{d}')
    thetas, values, starts, iterations, converged, messages = [], [], [], [], [], []
    for j in range(n_out):
        bounds = _log_bounds(config, d, second_moment[j])
        start = np.clip(initial.log_vector(j), bounds[:, 0], bounds[:, 1])
        theta, value, start_value, iters, ok, message = _fit_joint(
            start, bounds, inputs, targets[:, j], config)
        thetas.append(theta)
        values.append(value)
        starts.append(start_value)
        iterations.append(iters)
        converged.append(ok)
        messages.append(message)
    return FitResult(Hyperparameters.from_log_vectors(np.array(thetas)), np.array(values),
                     np.array(starts), np.array(iterations), np.array(converged), tuple(messages))


def _log_bounds(config: FitConfig, d: int, second_moment: float) -> np.ndarray:
    rows = [config.length_scale_bounds] * d + [
        tuple(second_moment * b for b in config.signal_variance_bounds),
        tuple(second_moment * b for b in config.noise_variance_bounds)]
    return np.log(np.array(rows))


def _fit_joint(start: np.ndarray, bounds: np.ndarray, inputs: np.ndarray, targets: np.ndarray,
               config: FitConfig):
    """(θ, log p at θ, log p at start, iterations, converged, message) for one joint."""
    # imported here: 0.3 s of CPU at start that every node process importing fl_learning.gp
    # paid, and only the fit worker uses
    from scipy.optimize import minimize

    count = len(inputs)

    def objective(theta: np.ndarray) -> Tuple[float, np.ndarray]:
        try:
            value, gradient = log_marginal_likelihood(theta, inputs, targets, config.jitter)
        except LinAlgError:
            return np.finfo(float).max / 4, np.zeros_like(theta)
        if not (np.isfinite(value) and np.isfinite(gradient).all()):
            return np.finfo(float).max / 4, np.zeros_like(theta)
        return -value / count, -gradient / count

    start_value = -objective(start)[0] * count
    result = minimize(objective, start, jac=True, method='L-BFGS-B', bounds=bounds,
                      options={'maxiter': config.max_iterations,
                               'ftol': config.relative_tolerance,
                               'gtol': config.gradient_tolerance})
    value = -objective(result.x)[0] * count
    if not (np.isfinite(result.x).all() and value >= start_value):
        return (start, start_value, start_value, int(result.nit), False,
                f'kept start values: {result.message}')
    return result.x, value, start_value, int(result.nit), bool(result.success), str(result.message)
