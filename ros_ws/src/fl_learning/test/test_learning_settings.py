"""The controller's learning settings (fl_learning.controller.LearningSettings) reach the learner's
configuration, in sample counts at the learning stride."""

from fl_learning.settings import SPARSE_CAPACITY, LearningSettings


def test_the_sparse_gp_settings_reach_the_learner():
    sparse = LearningSettings(forgetting_rate=1e-4, novelty_threshold=2e-3).learner_config().sparse
    assert (sparse.capacity, sparse.forgetting_rate, sparse.novelty_threshold) == (
        SPARSE_CAPACITY, 1e-4, 2e-3)
    assert LearningSettings(capacity=50).learner_config().sparse.capacity == 50


def test_the_hand_over_and_the_change_response_reach_the_learner():
    assert LearningSettings(hand_over=True).learner_config().hand_over
    assert not LearningSettings().learner_config().hand_over
    assert LearningSettings().learner_config().change_response == 'residual'
    assert LearningSettings(change_response='replace').learner_config().change_response == 'replace'


def test_times_become_sample_counts_at_the_stride():
    config = LearningSettings(stride=4, rate=1000.0, first_fit_at=2.0, refit_every=5.0,
                              fit_window=10.0, change_fit_after=1.0).learner_config()
    assert (config.first_fit_after, config.refit_every, config.window, config.change_samples) == (
        500, 1250, 2500, 250)


def test_the_fit_sample_count_reaches_the_learner():
    assert LearningSettings(fit_samples=150).learner_config().fit_samples == 150
    assert LearningSettings().learner_config().fit_samples == 300
