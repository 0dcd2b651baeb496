"""Gaussian-process regression of the FL mismatch (paper §4.1), ROS-free.

One conditionally independent GP per joint (eq. 22), squared-exponential ARD kernels, on
normalised inputs X = (q, q̇, q̈):

- :class:`ExactGP`: the paper's exact GP, incremental Cholesky, O(N²) per sample (reference).
- :class:`SparseOnlineGP`: bounded active set of M points shared by the joints, O(M²) per
  sample, forgetting for changed dynamics (the controller's default).
- :func:`fit_hyperparameters`: maximum marginal likelihood, a pure function for a worker.
- :class:`OnlineLearner`: what the learner node uses (validation, counters, fit schedule).
- :class:`PosteriorMean`: a snapshot of its mean f, as the controller evaluates it: kernel
  expansions (:class:`KernelExpansion`) on the GP's inputs (:class:`InputFeatures`).
- :func:`save_model` / :func:`load_model`: one ``.npz`` file.
- :func:`warm_up`: compile (or load from numba's cache) the loops of the 1 kHz path.
"""

from .exact import ExactConfig, ExactGP
from .expansion import KernelExpansion
from .features import InputFeatures
from .fit import FitConfig, FitResult, fit_hyperparameters, log_marginal_likelihood
from .hyperparameters import Hyperparameters
from .kernel import SquaredExponentialARD
from .learner import LearnerConfig, LearnerCounters, OnlineLearner
from .normalization import Normalization
from .posterior_mean import PosteriorMean
from .refit import FitOutcome, FitProblem, new_model, solve_fit
from .samples import UpdateResult
from .sparse import SparseConfig, SparseOnlineGP, warm_up
from .storage import load_model, read_model_file, save_model
from .window import SampleWindow

__all__ = ['ExactConfig', 'ExactGP', 'FitConfig', 'FitOutcome', 'FitProblem', 'FitResult',
           'Hyperparameters', 'InputFeatures', 'KernelExpansion', 'LearnerConfig', 'LearnerCounters', 'Normalization', 'OnlineLearner',
           'PosteriorMean', 'SampleWindow', 'SparseConfig', 'SparseOnlineGP', 'SquaredExponentialARD',
           'UpdateResult', 'fit_hyperparameters', 'load_model', 'log_marginal_likelihood',
           'new_model', 'read_model_file', 'save_model', 'solve_fit', 'warm_up']
