"""OnlineLearner (validation, counters, residual RMS, fit schedule, catch-up) and storage."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fl_learning.gp import (ExactConfig, FitConfig, Hyperparameters, LearnerConfig, OnlineLearner,
                            SparseConfig, load_model, save_model, solve_fit)
from fl_learning.gp import storage
from fl_learning.gp.residual import ResidualModel

N_JOINTS = 2
SCALES = np.array([2.0, 2.0, 1.5, 1.5, 10.0, 10.0])   # (q, q̇, q̈) scales of the two joints


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


def samples(count, seed=0, offset=0.0):
    """A two-joint periodic motion and a smooth 'mismatch' of it [N m]."""
    phase = 2 * np.pi * np.arange(count) / 500 + seed
    q = np.stack([np.sin(phase), 0.5 * np.cos(0.5 * phase)], axis=1)
    qd = np.stack([np.cos(phase), -0.25 * np.sin(0.5 * phase)], axis=1)
    qdd = np.stack([-np.sin(phase), -0.125 * np.cos(0.5 * phase)], axis=1)
    inputs = np.hstack([q, qd, qdd])
    outputs = np.stack([3.0 * np.sin(q[:, 0] + q[:, 1]) + 0.5 * qd[:, 0],
                        np.cos(q[:, 1]) * qdd[:, 0]], axis=1) + offset
    return inputs, outputs


def config(**changes):
    base = dict(sparse=SparseConfig(capacity=40), fit=FitConfig(max_iterations=30),
                first_fit_after=300, fit_samples=150, window=1000)
    base.update(changes)
    return LearnerConfig(**base)


def feed(learner, inputs, outputs):
    return [learner.absorb(x, y) for x, y in zip(inputs, outputs)]


def test_predict_returns_the_mismatch_in_newton_metres_and_learns_it():
    learner = OnlineLearner(N_JOINTS, SCALES, config(), output_scales=np.array([3.0, 1.0]))
    inputs, outputs = samples(3000)
    np.testing.assert_array_equal(learner.predict(*np.split(inputs[0], 3)), np.zeros(2))
    results = []
    for x, y in zip(inputs, outputs):
        results.append(learner.absorb(x, y))
        if learner.fit_due:
            learner.fit_now()
    assert {r.action for r in results} <= {'added', 'absorbed', 'replaced'}
    test_inputs, test_outputs = samples(200, seed=1)
    errors = learner.predict_batch(test_inputs) - test_outputs
    assert np.sqrt(np.mean(errors**2)) < 0.05 * np.sqrt(np.mean(test_outputs**2))
    f = learner.predict(test_inputs[7, :2], test_inputs[7, 2:4], test_inputs[7, 4:])
    np.testing.assert_allclose(f, learner.predict_batch(test_inputs[7:8])[0], rtol=1e-12)
    mean, variance = learner.predict_input(test_inputs[7], return_variance=True)
    np.testing.assert_array_equal(mean, f)
    assert np.all(variance >= 0.0)
    # The residual RMS is that of the residuals returned, in N m.
    residuals = np.array([r.residual for r in results[-50:]])
    assert np.all(learner.residual_rms < 0.05 * np.sqrt(np.mean(outputs**2, axis=0)))
    assert np.all(np.abs(residuals) < 0.2)


def test_invalid_samples_are_counted_and_explained_and_lose_nothing():
    learner = OnlineLearner(N_JOINTS, SCALES, config())
    inputs, outputs = samples(50)
    feed(learner, inputs, outputs)
    before = learner.predict_batch(inputs)
    bad = [(inputs[0][:5], outputs[0], 'x must have shape (6,)'),
           (inputs[0], outputs[0][:1], 'y must have shape (2,)'),
           (np.where(np.arange(6) == 2, np.nan, inputs[0]), outputs[0], 'x is not finite'),
           (inputs[0], np.array([np.inf, 0.0]), 'y is not finite'),
           ('not an array', outputs[0], 'x must have shape')]
    for x, y, reason in bad:
        result = learner.absorb(x, y)
        assert (result.accepted, result.action) == (False, 'rejected')
        assert reason in result.reason and reason in learner.last_reason
    counters = learner.counters
    assert (counters.received, counters.rejected, counters.absorbed) == (55, 5, 50)
    assert counters.added >= 1
    np.testing.assert_array_equal(learner.predict_batch(inputs), before)
    with pytest.raises(ValueError, match='qd must have shape'):
        learner.predict(np.zeros(2), np.zeros(3), np.zeros(2))


def test_exact_learner_rejects_samples_once_full():
    learner = OnlineLearner(N_JOINTS, SCALES, config(model='exact', exact=ExactConfig(capacity=30)))
    inputs, outputs = samples(40)
    results = feed(learner, inputs, outputs)
    assert [r.accepted for r in results] == [True] * 30 + [False] * 10
    assert 'full' in learner.last_reason
    assert (learner.counters.absorbed, learner.counters.rejected) == (30, 10)


def test_fit_schedule_fit_and_rebuild():
    learner = OnlineLearner(N_JOINTS, SCALES, config(refit_every=500))
    inputs, outputs = samples(1200)
    due = []
    for x, y in zip(inputs, outputs):
        learner.absorb(x, y)
        due.append(learner.fit_due)
        if learner.fit_due:
            outcome = learner.fit_now()
            assert outcome.result.converged.any()
    # First fit after 300 accepted samples, then 500 samples after each fit's snapshot.
    assert np.flatnonzero(due).tolist() == [299, 799]
    assert learner.counters.fits == 2
    assert not learner.hyperparameters.equals(Hyperparameters.default(N_JOINTS, 3 * N_JOINTS))


def test_fit_applied_later_catches_up_deterministically():
    """Snapshot at sample 300, solve 'elsewhere', apply 200 samples later: the rebuilt model
    absorbs the 200 samples it missed, ``catch_up_per_update`` per call, in arrival order."""
    inputs, outputs = samples(900)

    def run(apply_at):
        learner = OnlineLearner(N_JOINTS, SCALES, config(catch_up_per_update=3))
        problem, actions = None, []
        for step, (x, y) in enumerate(zip(inputs, outputs)):
            actions.append(learner.absorb(x, y).action)
            if learner.fit_due:
                problem = learner.fit_problem()
                assert not learner.fit_due
            if step == apply_at:
                learner.apply_fit(solve_fit(problem))
        return learner, actions

    learner, actions = run(apply_at=500)
    assert actions[501:601] == ['queued'] * 100   # 200 behind, 2 more per call
    assert 'queued' not in actions[601:]
    assert learner._through == learner.window.total == 900
    again, _ = run(apply_at=500)
    np.testing.assert_array_equal(learner.predict_batch(inputs), again.predict_batch(inputs))
    # Same samples, same fit; only the moment of applying differs: nearly the same model.
    earlier, _ = run(apply_at=300)
    np.testing.assert_allclose(learner.predict_batch(inputs), earlier.predict_batch(inputs),
                               atol=0.05 * np.abs(outputs).max())


def test_reset_forgets_everything():
    learner = OnlineLearner(N_JOINTS, SCALES, config())
    inputs, outputs = samples(400)
    feed(learner, inputs, outputs)
    learner.fit_now()
    learner.reset()
    assert learner.counters.received == learner.counters.fits == learner.model.size == 0
    assert len(learner.window) == 0 and learner.last_reason == ''
    assert learner.hyperparameters.equals(Hyperparameters.default(N_JOINTS, 3 * N_JOINTS))
    np.testing.assert_array_equal(learner.predict_batch(inputs), np.zeros_like(outputs))


@pytest.mark.parametrize('kind, width', [('sparse', 0.0), ('exact', 0.0), ('sparse', 0.1)],
                         ids=['sparse', 'exact', 'sparse, velocity features'])
def test_save_and_load_give_identical_predictions_and_updates(tmp_path, kind, width):
    learner = OnlineLearner(N_JOINTS, SCALES, config(model=kind, velocity_feature_width=width),
                            output_scales=np.array([2.0, 0.5]))
    inputs, outputs = samples(600)
    feed(learner, inputs[:400], outputs[:400])
    learner.fit_now()
    path = tmp_path / 'model.npz'
    learner.save(path)
    loaded = OnlineLearner.load(path)
    assert loaded.config == learner.config and loaded.counters.fits == 1
    assert loaded.hyperparameters.equals(learner.hyperparameters)
    np.testing.assert_array_equal(loaded.predict_batch(inputs), learner.predict_batch(inputs))
    mean, variance = learner.predict_input(inputs[5], return_variance=True)
    loaded_mean, loaded_variance = loaded.predict_input(inputs[5], return_variance=True)
    np.testing.assert_array_equal(loaded_mean, mean)
    np.testing.assert_array_equal(loaded_variance, variance)
    # It goes on learning exactly like the original.
    for model in (learner, loaded):
        feed(model, inputs[400:], outputs[400:])
    np.testing.assert_array_equal(loaded.predict_batch(inputs), learner.predict_batch(inputs))
    assert not loaded.fit_due                       # fitted already, no refit configured
    bare = tmp_path / 'bare.npz'
    save_model(bare, learner.model)
    np.testing.assert_array_equal(load_model(bare).predict_batch(learner.model_inputs(inputs[:5])),
                                  learner.model.predict_batch(learner.model_inputs(inputs[:5])))
    with pytest.raises(ValueError, match='bare model'):
        OnlineLearner.load(bare)


def test_loading_a_wrong_file_fails_clearly(tmp_path, monkeypatch):
    other = tmp_path / 'other.npz'
    np.savez(other, weights=np.zeros(3))
    with pytest.raises(ValueError, match='not a fl_learning.gp model file'):
        load_model(other)
    learner = OnlineLearner(N_JOINTS, SCALES, config())
    feed(learner, *samples(20))
    monkeypatch.setattr(storage, 'FORMAT_VERSION', 99)
    newer = tmp_path / 'newer.npz'
    learner.save(newer)
    monkeypatch.undo()
    with pytest.raises(ValueError, match='format version 99'):
        load_model(newer)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['newer.npz', 'other.npz']  # no temp files


def test_learners_fed_the_same_samples_are_bit_identical():
    inputs, outputs = samples(700)
    learners = [OnlineLearner(N_JOINTS, SCALES, config()) for _ in range(2)]
    for learner in learners:
        for x, y in zip(inputs, outputs):
            learner.absorb(x, y)
            if learner.fit_due:
                learner.fit_now()
    np.testing.assert_array_equal(learners[0].predict_batch(inputs), learners[1].predict_batch(inputs))
    np.testing.assert_array_equal(learners[0].residual_rms, learners[1].residual_rms)


def test_a_handed_over_fit_catches_up_before_it_replaces_the_model():
    """With ``hand_over``: snapshot after 300 samples, apply 201 samples later; the rebuilt model
    absorbs the 201 samples it missed, ``catch_up_per_update`` per call, in arrival order, while
    the current model keeps predicting and learning; it replaces that model once it has caught
    up (at once when applied at its snapshot), and no fit is due in between."""
    inputs, outputs = samples(900)

    def run(apply_at, hand_over=True):
        learner = OnlineLearner(N_JOINTS, SCALES, config(catch_up_per_update=3, hand_over=hand_over))
        problem, models, lags, due, actions = None, [], [], [], []
        for step, (x, y) in enumerate(zip(inputs, outputs)):
            actions.append(learner.absorb(x, y).action)
            if learner.fit_due:
                problem = learner.fit_problem()
            if step == apply_at:
                learner.apply_fit(solve_fit(problem))
            models.append(learner.model)
            lags.append(learner.candidate_lag)
            due.append(learner.fit_due)
        return learner, models, lags, due, actions

    learner, models, lags, due, actions = run(apply_at=500)
    # 2 samples gained per call: 201 behind, 199, ..., 1, caught up.
    assert lags[500:502] == [201, 199] and lags[600] == 1 and lags[601:] == [0] * 299
    assert all(model is models[0] for model in models[:601])     # the old model until then
    assert all(model is learner.model for model in models[601:]) and learner.model is not models[0]
    assert learner.counters.fits == 1 and not any(due[300:]) and 'queued' not in actions
    again, *_ = run(apply_at=500)
    np.testing.assert_array_equal(learner.predict_batch(inputs), again.predict_batch(inputs))
    at_once, at_once_models, *_ = run(apply_at=299)
    assert at_once_models[299] is at_once.model is not at_once_models[298]
    # The same samples and fit as without the hand-over: nearly the same model in the end.
    plain, plain_models, *_ = run(apply_at=500, hand_over=False)
    assert plain_models[500] is plain.model                       # swapped as it was applied
    np.testing.assert_allclose(learner.predict_batch(inputs), plain.predict_batch(inputs),
                               atol=0.05 * np.abs(outputs).max())
    with pytest.raises(ValueError, match='catch_up_per_update'):
        config(catch_up_per_update=1, hand_over=True)


def test_a_change_of_the_dynamics_triggers_a_fit_on_the_samples_since_then():
    """A step in the target after the scheduled fit (a payload): detected within a few samples,
    fitted on what came after it only, and then learnt far better than by online updates alone;
    stationary data never trigger it."""
    inputs, outputs = samples(3000)
    step, change_samples = 1500, 500                     # one period of joint 1's motion
    outputs[step:] += np.array([1.5, -1.0])

    def run(change_ratio):
        learner = OnlineLearner(N_JOINTS, SCALES, config(refit_every=0, change_ratio=change_ratio,
                                                         change_samples=change_samples))
        due, fitted_on, residuals = [], [], []
        for i, (x, y) in enumerate(zip(inputs, outputs)):
            residuals.append(learner.absorb(x, y).residual)
            if learner.fit_due:
                due.append(i)
                problem = learner.fit_problem()
                fitted_on.append(len(problem.inputs))
                learner.apply_fit(solve_fit(problem))
        rms = np.sqrt(np.mean(np.square(residuals[-500:])))
        return learner, due, fitted_on, rms

    learner, due, fitted_on, rms = run(LearnerConfig().change_ratio)
    assert learner.counters.changes == 1 and learner.counters.fits == 2
    detected = due[1] + 1 - change_samples
    assert due[0] == 299 and step <= detected < step + 20
    assert fitted_on == [300, change_samples + int(LearnerConfig().change_time_constant)]
    _, due_without, _, rms_without = run(0.0)
    assert due_without == [299]
    assert rms < 0.3 * rms_without
    quiet = OnlineLearner(N_JOINTS, SCALES, config(refit_every=0))
    inputs, outputs = samples(3000, seed=2)
    for x, y in zip(inputs, outputs):
        quiet.absorb(x, y)
        if quiet.fit_due:
            quiet.fit_now()
    assert quiet.counters.changes == 0 and quiet.counters.fits == 1


def test_a_residual_change_response_keeps_what_was_learnt_and_learns_the_difference(tmp_path):
    """``change_response='residual'``: at the detection the model becomes the frozen base of a
    residual model whose new part learns the step online (no fit of the change). After the same
    step in the target it predicts better than the model rebuilt from the samples since the
    change, the base never moves, a later fit is of the new part, on the samples since the
    change, with targets y − f_base, and the model saves and loads with its base."""
    inputs, outputs = samples(3000)
    step = 1500
    outputs[step:] += np.array([1.5, -1.0])

    def run(response):
        learner = OnlineLearner(N_JOINTS, SCALES, config(refit_every=0, change_samples=500,
                                                         change_response=response))
        residuals, due, frozen = [], [], None
        for i, (x, y) in enumerate(zip(inputs, outputs)):
            residuals.append(learner.absorb(x, y).residual)
            if frozen is None and isinstance(learner.model, ResidualModel):
                frozen = learner.model.base.predict_batch(inputs[:100])   # at the detection
            if learner.fit_due:
                due.append(i)
                learner.apply_fit(solve_fit(learner.fit_problem()))
        return learner, np.sqrt(np.mean(np.square(residuals[-500:]))), due, frozen

    residual, residual_rms, due, frozen = run('residual')
    _, replaced_rms, replaced_due, _ = run('replace')
    assert isinstance(residual.model, ResidualModel) and residual.counters.changes == 1
    assert due == [299] and len(replaced_due) == 2            # no fit of the change itself
    assert residual_rms < 0.5 * replaced_rms
    base = residual.model.base
    np.testing.assert_array_equal(base.predict_batch(inputs[:100]), frozen)
    problem = residual.fit_problem()                         # a later fit: of the new part
    since = residual._residual_from
    assert step <= since + int(LearnerConfig().change_time_constant) < step + 20
    assert len(problem.inputs) == residual.window.total - max(residual.window.oldest, since)
    np.testing.assert_allclose(problem.outputs, residual.window.arrays()[1][-len(problem.inputs):]
                               - base.predict_batch(problem.inputs))
    residual.apply_fit(solve_fit(problem))
    assert isinstance(residual.model, ResidualModel) and residual.model.base is base
    # Saved and loaded, it is the same residual model: same predictions, same later updates.
    residual.save(tmp_path / 'residual.npz')
    loaded = OnlineLearner.load(tmp_path / 'residual.npz')
    assert isinstance(loaded.model, ResidualModel)
    np.testing.assert_array_equal(loaded.model.base.predict_batch(inputs[:100]), frozen)
    np.testing.assert_array_equal(loaded.predict_batch(inputs), residual.predict_batch(inputs))
    for model in (residual, loaded):
        feed(model, inputs[-200:], outputs[-200:] + 0.5)
    np.testing.assert_array_equal(loaded.predict_batch(inputs), residual.predict_batch(inputs))
    with pytest.raises(ValueError, match='change_response'):
        config(change_response='forget')


@pytest.mark.parametrize('hand_over', [False, True])
def test_a_fit_in_progress_at_a_residual_change_response_is_dropped(hand_over):
    """A fit snapshotted before the change describes the dynamics before it: applied after the
    detection, it neither replaces the residual model nor wakes the resting detector."""
    inputs, outputs = samples(2500)
    outputs[1500:] += np.array([1.5, -1.0])
    learner = OnlineLearner(N_JOINTS, SCALES, config(refit_every=1150, change_response='residual',
                                                     hand_over=hand_over))
    problem = None
    for i, (x, y) in enumerate(zip(inputs, outputs)):
        learner.absorb(x, y)
        if learner.fit_due:
            problem = learner.fit_problem()                  # at 299, and at 1449 before the step
            if i == 299:
                learner.apply_fit(solve_fit(problem))       # arms the detector
        if i == 1700:
            assert isinstance(learner.model, ResidualModel) and learner.counters.changes == 1
            residual, armed = learner.model, learner._armed_at
            learner.apply_fit(solve_fit(problem))
            assert learner.model is residual and learner._armed_at == armed
            assert learner.counters.fits == 1 and learner.candidate_lag == 0
    assert learner.counters.changes == 1 and learner.model is residual


def test_velocity_features_append_tanh_of_the_velocities_to_the_scaled_inputs():
    learner = OnlineLearner(N_JOINTS, SCALES, config(velocity_feature_width=0.1))
    inputs, outputs = samples(400)
    features = learner.model_inputs(inputs)
    assert learner.model_dim == learner.model.dim == features.shape[1] == 4 * N_JOINTS
    np.testing.assert_array_equal(features[:, :6], learner.normalization.inputs(inputs))
    np.testing.assert_allclose(features[:, 6:], np.tanh(inputs[:, 2:4] / 0.1), rtol=1e-15)
    np.testing.assert_array_equal(learner.model_inputs(inputs[7]), features[7])
    feed(learner, inputs[:300], outputs[:300])
    learner.fit_now()
    assert learner.hyperparameters.dim == 4 * N_JOINTS
    # The GP sees the features: its prediction is that of the model at the featured input.
    np.testing.assert_array_equal(learner.predict(*np.split(inputs[350], 3)),
                                  learner.normalization.mean_to_outputs(
                                      learner.model.predict(features[350])))
    assert OnlineLearner(N_JOINTS, SCALES, config()).model.dim == 3 * N_JOINTS


def test_invalid_learner_configuration_is_refused():
    for bad in (dict(model='gpu'), dict(window=0), dict(first_fit_after=-1),
                dict(catch_up_per_update=0), dict(residual_time_constant=0.5),
                dict(change_ratio=0.5), dict(change_time_constant=2000.0), dict(change_samples=1),
                dict(velocity_feature_width=-0.1), dict(velocity_feature_width=float('nan'))):
        with pytest.raises(ValueError):
            LearnerConfig(**bad)
    with pytest.raises(ValueError, match='input_scales'):
        OnlineLearner(N_JOINTS, np.ones(5))
    with pytest.raises(ValueError, match='hyperparameters'):
        OnlineLearner(N_JOINTS, SCALES, hyperparameters=Hyperparameters.default(3, 9))
