"""The online learner the FL controller uses: f(q, q̇, q̈) ≈ unmodelled torques (eqs. 10–13).

It owns the GP (sparse by default, exact on request), the input/output normalisation, sample
validation and counters, the running residual RMS, the retained window of samples and the
hyperparameter fit schedule. Nothing here blocks for longer than a few updates: fits run through
:meth:`OnlineLearner.fit_problem` → :func:`solve_fit` (anywhere) → :meth:`OnlineLearner.apply_fit`.

Training samples (eq. 12) are X = (q, q̇, q̈_g) ∈ R^{3n}, Y = M̂(q̈_d - q̈_g) + f ∈ R^n; predictions
take (q, q̇, q̈_d) (eq. 13). Units: rad, rad/s, rad/s² in; N m out.
"""

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Tuple, Union

import numpy as np

from .exact import ExactConfig
from .features import InputFeatures
from .fit import FitConfig
from .hyperparameters import Hyperparameters
from .normalization import Normalization
from .posterior_mean import PosteriorMean
from .refit import MODEL_KINDS, FitOutcome, FitProblem, Model, new_model, solve_fit
from .residual import ResidualModel
from .samples import QUEUED, REJECTED, REPLACED, ADDED, UpdateResult, rejected, sample_problem
from .sparse import SparseConfig, warm_up
from .storage import read_model_file, save_model
from .window import SampleWindow


CHANGE_RESPONSES = ('replace', 'residual')


@dataclass(frozen=True)
class LearnerConfig:
    """Configuration of :class:`OnlineLearner`.

    :param model: 'sparse' (bounded cost, the default) or 'exact' (the paper's method).
    :param first_fit_after: accepted samples before the first fit is due (2 s at 1 kHz);
        0 disables automatic fits (:meth:`OnlineLearner.fit_now` still works).
    :param refit_every: accepted samples from one fit's snapshot to the next fit (5 s at 1 kHz:
        hyperparameters fitted on the first 2 s of a task are refined on a longer window);
        0: no refits.
    :param fit_samples: samples the fit uses, evenly spaced over the window (O(N³) per
        likelihood evaluation).
    :param window: samples retained for fits and rebuilds (10 s at 1 kHz).
    :param catch_up_per_update: most samples a model rebuilt by a fit absorbs per
        :meth:`~OnlineLearner.absorb` call, catching up on the samples that arrived after the
        fit's snapshot.
    :param hand_over: False: the rebuilt model replaces the current one as the fit is applied and
        catches up while it predicts. True: it catches up while the current model keeps
        predicting and learning, and replaces it once it has every sample (needs
        ``catch_up_per_update`` ≥ 2); the README's *Across arms* compares the two.
    :param residual_time_constant: samples of the running residual RMS (exponential average).
    :param change_ratio: κ; a change of the dynamics (e.g. a payload) is detected when some
        joint's short-term residual RMS exceeds κ times its running residual RMS; a fit on the
        samples since then is due ``change_samples`` later, outside the schedule. 0: off.
    :param change_time_constant: samples of the short-term residual RMS.
    :param change_samples: samples after a detection before its fit (and after any fit before
        the detector is armed again).
    :param change_response: what a detected change does to the model. ``replace``: the change's
        fit rebuilds it from the samples since the change alone. ``residual``: at the detection
        the model in use stops learning and becomes the base of a
        :class:`~fl_learning.gp.residual.ResidualModel`, whose new part learns y − f_base from
        then on, online, with the hyperparameters in use (no fit of the change: on the payload
        scenario the part fitted on the first second after the change tracked worse than the one
        learning online); a later scheduled fit is of that part, on the samples since the change.
    :param velocity_feature_width: w [rad/s]; > 0 adds n inputs tanh(q̇_j / w) to the GP's
        (a kernel on X warped by them, still a function of X), so that a squared-exponential
        kernel can follow the sign-like change of Coulomb and Stribeck friction at q̇_j = 0
        with a length scale that also suits the rest of the mismatch. 0: off.
    """

    model: str = 'sparse'
    sparse: SparseConfig = field(default_factory=SparseConfig)
    exact: ExactConfig = field(default_factory=ExactConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    first_fit_after: int = 2000
    refit_every: int = 5000
    fit_samples: int = 300
    window: int = 10_000
    catch_up_per_update: int = 3
    residual_time_constant: float = 1000.0
    change_ratio: float = 4.0
    change_time_constant: float = 50.0
    change_samples: int = 250
    velocity_feature_width: float = 0.0
    hand_over: bool = False
    change_response: str = 'replace'

    def __post_init__(self) -> None:
        if self.model not in MODEL_KINDS:
            raise ValueError(f'model must be one of {MODEL_KINDS}, got {self.model!r}')
        for name in ('first_fit_after', 'refit_every'):
            if getattr(self, name) < 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        for name in ('fit_samples', 'window', 'catch_up_per_update'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name} must be >= 1, got {getattr(self, name)}')
        if self.change_response not in CHANGE_RESPONSES:
            raise ValueError(f'change_response must be one of {CHANGE_RESPONSES}, got '
                             f'{self.change_response!r}')
        if self.hand_over and self.catch_up_per_update < 2:
            raise ValueError(f'a hand-over needs catch_up_per_update >= 2 (the rebuilt model must '
                             f'gain on the arriving samples), got {self.catch_up_per_update}')
        if not self.residual_time_constant >= 1.0:
            raise ValueError(f'residual_time_constant must be >= 1, got '
                             f'{self.residual_time_constant}')
        if not (self.change_ratio == 0.0 or self.change_ratio > 1.0):
            raise ValueError(f'change_ratio must be 0 (off) or > 1, got {self.change_ratio}')
        if not 1.0 <= self.change_time_constant < self.residual_time_constant:
            raise ValueError(f'change_time_constant must be in [1, residual_time_constant), '
                             f'got {self.change_time_constant}')
        if self.change_samples < 2:
            raise ValueError(f'change_samples must be >= 2, got {self.change_samples}')
        if not self.velocity_feature_width >= 0.0:
            raise ValueError(f'velocity_feature_width must be >= 0 rad/s (0: off), got '
                             f'{self.velocity_feature_width}')

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> 'LearnerConfig':
        nested = {'sparse': SparseConfig, 'exact': ExactConfig, 'fit': FitConfig}
        return cls(**{key: nested[key](**value) if key in nested else value
                      for key, value in data.items()})


@dataclass
class LearnerCounters:
    """Sample counts since construction or :meth:`OnlineLearner.reset`.

    received: offered to :meth:`~OnlineLearner.absorb`; rejected: refused (invalid, or the exact
    GP full); absorbed: taken in by the model (added + replaced + projected); added / replaced:
    of those, the ones that grew or changed the active set; fits: fits applied; changes:
    changes of the dynamics detected.
    """

    received: int = 0
    rejected: int = 0
    absorbed: int = 0
    added: int = 0
    replaced: int = 0
    fits: int = 0
    changes: int = 0


class OnlineLearner:
    """Online GP regression of the FL mismatch for ``n_joints`` joints.

    :param n_joints: n; inputs are R^{3n}, outputs R^n.
    :param input_scales: s_x (3n,) for (q, q̇, q̈), e.g. from joint limits; default ones.
    :param config: see :class:`LearnerConfig`.
    :param output_scales: s_y (n,) [N m], e.g. expected mismatch magnitudes; default ones.
    :param hyperparameters: start values in normalised units; default
        :meth:`Hyperparameters.default`. If given, every fit starts from them, otherwise from
        data-driven values (:func:`fit_hyperparameters`), not from the previous fit: a warm start
        from a fit on a short window was measured to get stuck in worse optima.
    """

    def __init__(self, n_joints: int, input_scales: Optional[np.ndarray] = None,
                 config: LearnerConfig = LearnerConfig(),
                 output_scales: Optional[np.ndarray] = None,
                 hyperparameters: Optional[Hyperparameters] = None):
        if n_joints < 1:
            raise ValueError(f'n_joints must be >= 1, got {n_joints}')
        self.n_joints = n_joints
        self.dim = 3 * n_joints
        self.config = config
        self.normalization = Normalization.create(self.dim, n_joints, input_scales, output_scales)
        self.features = InputFeatures(self.normalization, config.velocity_feature_width)
        self.model_dim = self.features.dim
        self._warm_start = hyperparameters is not None
        if hyperparameters is None:
            hyperparameters = Hyperparameters.default(n_joints, self.model_dim)
        if (hyperparameters.n_out, hyperparameters.dim) != (n_joints, self.model_dim):
            raise ValueError(f'hyperparameters are for {hyperparameters.n_out} outputs on R^'
                             f'{hyperparameters.dim}, need {n_joints} on R^{self.model_dim}')
        self._initial_hyperparameters = hyperparameters
        self._query = np.empty(self.dim)
        warm_up()
        self.reset()

    def reset(self) -> None:
        """Forget all samples, fits and counters; back to the initial hyperparameters."""
        config = self.config
        self.model = new_model(config.model, self._initial_hyperparameters, config.sparse,
                               config.exact)
        self.window = SampleWindow(config.window, self.model_dim, self.n_joints)
        self.counters = LearnerCounters()
        self.last_reason = ''
        self._through = 0               # window samples the model has processed
        self._candidate: Optional[Model] = None     # a rebuilt model catching up (hand_over)
        self._candidate_through = 0                 # window samples the candidate has absorbed
        self._residual_from: Optional[int] = None   # window sample the residual model learns from
        self._fitting_base: Optional[Model] = None  # the base the fit in progress is relative to
        self._fit_outdated = False      # the fit in progress predates a residual change response
        self._mean_square = np.zeros(self.n_joints)
        self._recent_mean_square = np.zeros(self.n_joints)
        self._residual_count = 0
        self._fit_pending = False
        self._next_fit_at = config.first_fit_after
        self._change_at: Optional[int] = None       # window sample a change was detected at
        self._fitting_change: Optional[int] = None  # the change the fit in progress is for
        self._armed_at: Optional[int] = None        # detector armed from this sample (after a fit)

    @property
    def hyperparameters(self) -> Hyperparameters:
        return self.model.hyperparameters

    # ------------------------------------------------------------------ prediction

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """f(q, q̇, q̈_d) (n,) [N m], the compensation torque of eq. (10); mean only."""
        n = self.n_joints
        for name, value in (('q', q), ('qd', qd), ('qdd', qdd)):
            if np.shape(value) != (n,):
                raise ValueError(f'{name} must have shape ({n},), got {np.shape(value)}')
        query = self._query
        query[:n] = q
        query[n:2 * n] = qd
        query[2 * n:] = qdd
        return self.normalization.mean_to_outputs(self.model.predict(self.model_inputs(query)))

    def predict_input(self, x: np.ndarray, return_variance: bool = False
                      ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """Mean (n,) [N m] and, on request, variance of f (n,) [N² m²] at x = (q, q̇, q̈) (3n,)."""
        result = self.model.predict(self.model_inputs(np.asarray(x, dtype=float)), return_variance)
        if not return_variance:
            return self.normalization.mean_to_outputs(result)
        return (self.normalization.mean_to_outputs(result[0]),
                self.normalization.variance_to_outputs(result[1]))

    def predict_batch(self, inputs: np.ndarray) -> np.ndarray:
        """Means (N, n) [N m] at N inputs (N, 3n)."""
        return self.normalization.mean_to_outputs(
            self.model.predict_batch(self.model_inputs(np.asarray(inputs, dtype=float))))

    def model_inputs(self, x: np.ndarray) -> np.ndarray:
        """The GP's input φ(x) for X = (q, q̇, q̈) (3n,) or a batch (N, 3n) (:mod:`.features`)."""
        return self.features(x)

    def posterior_mean(self) -> PosteriorMean:
        """A snapshot of the model's mean f, predicting as :meth:`predict` does (copies)."""
        return PosteriorMean(self.features, self.model.expansions())

    @property
    def residual_rms(self) -> np.ndarray:
        """Running RMS (n,) [N m] of Y - f(X) predicted before each sample was absorbed
        (exponential average over ``residual_time_constant`` samples)."""
        return self.normalization.mean_to_outputs(np.sqrt(self._mean_square))

    # ------------------------------------------------------------------ learning

    def absorb(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """Offer one sample X = (q, q̇, q̈_g) (3n,), Y (n,) [N m] (eq. 12).

        Never raises for bad data: an invalid sample is rejected with the reason (also in
        :attr:`last_reason`). The residual in the result is in N m.
        """
        self.counters.received += 1
        problem = sample_problem(x, y, self.dim, self.n_joints)
        if problem:
            return self._rejected(problem)
        self.window.push(self.model_inputs(np.asarray(x, dtype=float)),
                         self.normalization.outputs(np.asarray(y, dtype=float)))
        result = self._catch_up()
        self._catch_up_candidate()
        return result

    @property
    def candidate_lag(self) -> int:
        """Samples a handed-over model still has to absorb before it replaces the current one
        (0: none waiting)."""
        return 0 if self._candidate is None else self.window.total - self._candidate_through

    def _catch_up(self) -> UpdateResult:
        """Let the model absorb pending window samples in order, at most the configured number."""
        window = self.window
        self._through = max(self._through, window.oldest)
        result = UpdateResult(True, QUEUED)
        for _ in range(min(window.total - self._through, self.config.catch_up_per_update)):
            result = self._learn(*window.sample(self._through))
            self._through += 1
        return result if self._through == window.total else UpdateResult(True, QUEUED)

    def _catch_up_candidate(self) -> None:
        """A handed-over model absorbs pending window samples in order, at most
        ``catch_up_per_update``; once it has them all it replaces the current model."""
        candidate, window = self._candidate, self.window
        if candidate is None:
            return
        through = max(self._candidate_through, window.oldest)
        for _ in range(min(window.total - through, self.config.catch_up_per_update)):
            candidate._absorb(*window.sample(through))
            through += 1
        self._candidate_through = through
        if through == window.total:
            self._candidate = None
            self._swap(candidate, through)

    def _swap(self, model: Model, through: int) -> None:
        """``model``, which has absorbed the first ``through`` window samples, predicts from now on."""
        self.model = model
        self._through = through
        self.counters.fits += 1
        self._fit_pending = False

    def _learn(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        result = self.model._absorb(x, y)
        if result.action == REJECTED:
            return self._rejected(result.reason)
        counters = self.counters
        counters.absorbed += 1
        counters.added += result.action == ADDED
        counters.replaced += result.action == REPLACED
        self._residual_count += 1
        config = self.config
        square = result.residual**2
        weight = 1.0 / min(self._residual_count, config.residual_time_constant)
        self._mean_square += weight * (square - self._mean_square)
        weight = 1.0 / min(self._residual_count, config.change_time_constant)
        self._recent_mean_square += weight * (square - self._recent_mean_square)
        if (config.change_ratio and self._change_at is None and self._armed_at is not None
                and self._through >= self._armed_at
                and (self._recent_mean_square > config.change_ratio**2 * self._mean_square).any()):
            counters.changes += 1
            if config.change_response == 'residual':
                self._learn_residual_from(self._through)
            else:
                self._change_at = self._through
        return dataclasses.replace(result,
                                   residual=self.normalization.mean_to_outputs(result.residual))

    def _learn_residual_from(self, detected: int) -> None:
        """The model in use becomes the frozen base of a residual model; its new part (same kind,
        same hyperparameters) learns from the next sample on, and later fits use the samples from
        ``change_time_constant`` before the detection. The detector rests for ``change_samples``
        (the new part's first residuals are the change itself). A fit in progress, or a model
        catching up, describes the dynamics before the change: it will be dropped."""
        config = self.config
        self._fit_outdated = self._fit_pending
        self._candidate = None
        delta = new_model(config.model, self.model.hyperparameters, config.sparse, config.exact)
        self.model = ResidualModel(self.model, delta)
        self._residual_from = detected - int(config.change_time_constant)
        self._armed_at = detected + config.change_samples

    def _rejected(self, reason: str) -> UpdateResult:
        self.counters.rejected += 1
        self.last_reason = reason
        return rejected(reason)

    # ------------------------------------------------------------------ hyperparameter fits

    @property
    def fit_due(self) -> bool:
        """A fit is due (the schedule's, or a detected change's) and none is in progress."""
        scheduled = self._next_fit_at > 0 and self.window.total >= self._next_fit_at
        return not self._fit_pending and (scheduled or self.change_fit_due)

    @property
    def change_fit_due(self) -> bool:
        """A detected change has been followed by ``change_samples`` samples: its fit is due."""
        return (self._change_at is not None
                and self.window.total >= self._change_at + self.config.change_samples)

    def fit_problem(self) -> FitProblem:
        """Snapshot the window for :func:`solve_fit` and mark a fit as in progress.

        After a detected change only the samples since the change (from ``change_time_constant``
        samples before its detection) are used, for the hyperparameters and the rebuilt model:
        what was learnt before describes other dynamics.
        """
        if len(self.window) < 2:
            raise ValueError(f'need at least 2 samples to fit, have {len(self.window)}')
        inputs, outputs = self.window.arrays()
        config = self.config
        start = self.window.oldest
        if self.change_fit_due:
            start = max(start, self._change_at - int(config.change_time_constant))
            self._fitting_change, self._change_at = self._change_at, None
        if self._residual_from is not None:
            start = max(start, self._residual_from)
        inputs, outputs = inputs[start - self.window.oldest:], outputs[start - self.window.oldest:]
        if isinstance(self.model, ResidualModel):
            outputs = self.model.residual_targets(inputs, outputs)
            self._fitting_base = self.model.base
        initial = self._initial_hyperparameters if self._warm_start else None
        self._fit_pending = True
        return FitProblem(inputs, outputs, self.window.total, initial, config.model,
                          config.sparse, config.exact, config.fit, config.fit_samples)

    def apply_fit(self, outcome: FitOutcome, late: int = 0) -> None:
        """Swap in the rebuilt model (O(1)); the samples that arrived after the snapshot are
        absorbed by the next :meth:`absorb` calls, ``catch_up_per_update`` at a time. With
        ``hand_over`` the current model keeps predicting until the rebuilt one has caught up (at
        once if nothing arrived); no other fit starts before that. A fit that started before a
        residual change response is dropped (it describes the dynamics before the change).

        :param late: samples received after the fit was due to take effect (realtime: its worker
            took longer, fl_learning.fit_scheduler). The change detector rests as many samples
            more, so that it is armed as far before the end of the catch-up as after a fit on
            time: a model fitted on older samples and still catching up has larger residuals
            than the one it replaced, which is not a change of the dynamics (measured: a fit 6 s
            late on 2 cores, a change detected during its catch-up and the model rebuilt)."""
        model = outcome.model
        if (model.n_out, model.dim) != (self.n_joints, self.model_dim):
            raise ValueError(f'fitted model is for {model.n_out} outputs on R^{model.dim}, '
                             f'need {self.n_joints} on R^{self.model_dim}')
        if self._fit_outdated:
            self._fit_outdated = self._fit_pending = False
        else:
            base = self._fitting_base
            self._hand_over(model if base is None else ResidualModel(base, model), outcome.through)
            self._change_at = self._fitting_change = None
            self._armed_at = outcome.through + self.config.change_samples + late
        self._fitting_base = None
        self._next_fit_at = outcome.through + self.config.refit_every if self.config.refit_every else 0

    def _hand_over(self, model: Model, through: int) -> None:
        """The rebuilt ``model`` (it has absorbed ``through`` window samples) takes over: at once,
        or with ``hand_over`` once it has caught up."""
        if self.config.hand_over:
            self._candidate, self._candidate_through = model, through
            if self.candidate_lag == 0:
                self._catch_up_candidate()
        else:
            self._swap(model, through)

    def abandon_fit(self) -> None:
        """Forget a fit in progress (e.g. its worker failed): the schedule's fit, or a detected
        change's, is due again."""
        self._fit_pending = self._fit_outdated = False
        self._fitting_base = None
        if self._fitting_change is not None:
            self._change_at, self._fitting_change = self._fitting_change, None

    def fit_now(self) -> FitOutcome:
        """Fit and rebuild synchronously (offline use, tests); returns the outcome."""
        outcome = solve_fit(self.fit_problem())
        self.apply_fit(outcome)
        return outcome

    # ------------------------------------------------------------------ storage

    def save(self, path: Union[str, Path]) -> None:
        """Write the model (a residual model with its frozen base), normalisation, configuration
        and fit count to one file."""
        save_model(path, self.model, self.normalization,
                   {'learner_config': self.config.to_dict(), 'n_joints': self.n_joints,
                    'fits': self.counters.fits})

    @classmethod
    def load(cls, path: Union[str, Path]) -> 'OnlineLearner':
        """A learner that predicts exactly as the saved one; its window and counters start empty
        (the fit count is kept, so a fitted model is not refitted before ``refit_every``)."""
        stored = read_model_file(path)
        metadata = stored.metadata
        if 'learner_config' not in metadata or stored.normalization is None:
            raise ValueError(f'{path} holds a bare model, not an OnlineLearner')
        normalization = stored.normalization
        learner = cls(int(metadata['n_joints']), normalization.input_scales,
                      LearnerConfig.from_dict(metadata['learner_config']),
                      normalization.output_scales, stored.model.hyperparameters)
        learner.model = stored.model
        learner.counters.fits = int(metadata['fits'])
        if learner.counters.fits:
            learner._next_fit_at = learner.config.refit_every
            learner._armed_at = learner.config.change_samples
        return learner
