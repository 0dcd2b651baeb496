"""GP learner: 1 kHz hot-path cost, exact vs sparse cost curve, accuracy vs active-set size M.

Data: the paper's task on the simulated iiwa 7 (20 % parameter deviation + friction, nominal FL
without compensation, fl_sim's in-process closed loop): X = (q, q̇, q̈_g), Y = M̂(q̈_d - q̈_g) (eq. 12),
inputs normalised by the joint limits (position half-range, velocity limit, 10 rad/s²).
Hyperparameters are fitted once (marginal likelihood, evenly spaced samples) and shared by all
models. Held-out samples: every fifth 200 ms block of the training span, never absorbed.
BLAS runs single-threaded (threadpoolctl), as the controller should: on this 2-core machine
multi-threaded OpenBLAS is ~25x slower for these matrix sizes when the other core is busy.
"""

import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from bench.common import print_table, summary_us, time_calls_us
from fl_learning.gp import (ExactConfig, ExactGP, LearnerConfig, Normalization, OnlineLearner,
                            SparseConfig, SparseOnlineGP, fit_hyperparameters)
from fl_learning.robot_model import RobotModel
from fl_mpc.reference import SinusoidalReference
from fl_learning.controller import CompensatedFL
from fl_learning.settings import LearningSettings
from fl_sim.closed_loop import PdTracking, run_closed_loop
from fl_sim.description import iiwa7_urdf
from fl_sim.plant import Plant, PlantConfig

ACCELERATION_SCALE = 10.0   # rad/s², normalisation of q̈
BLOCK = 200                 # samples per held-out block (every fifth)


def plant_samples(seconds: float):
    """Samples of the paper's task without compensation: X (N, 21) [rad, rad/s, rad/s²],
    Y (N, 7) [N m] and the input scales (21,)."""
    nominal = RobotModel.from_urdf_string(iiwa7_urdf())
    task = PdTracking(SinusoidalReference.paper_task())
    q0, qd0, _ = task.reference.sample(0.0)
    plant = Plant(nominal, PlantConfig(initial_q=q0, initial_qd=qd0))
    log = run_closed_loop(plant, CompensatedFL(nominal), None, task, int(round(seconds / plant.config.period)))
    limits = nominal.limits
    scales = np.concatenate([(limits.position_upper - limits.position_lower) / 2, limits.velocity,
                             np.full(nominal.n, ACCELERATION_SCALE)])
    return np.hstack([log.q_measured, log.qd_measured, log.qdd_gramian]), log.target, scales


def relative_rmse(model, inputs, outputs):
    error = model.predict_batch(inputs) - outputs
    return np.sqrt(np.mean(error**2, axis=0)) / np.sqrt(np.mean(outputs**2, axis=0))


def timed_stream(model, inputs, outputs):
    """Update then predict (mean, all joints) per sample, timed separately [µs]."""
    clock = time.perf_counter_ns
    update, predict = np.empty(len(inputs)), np.empty(len(inputs))
    for i, (x, y) in enumerate(zip(inputs, outputs)):
        start = clock()
        model.update(x, y)
        middle = clock()
        model.predict(x)
        predict[i], update[i] = clock() - middle, middle - start
    return update * 1e-3, predict * 1e-3


def run(quick: bool) -> dict:
    with threadpool_limits(1):
        return _run(quick)


def _run(quick: bool) -> dict:
    seconds = 6.0 if quick else 10.0
    raw_inputs, outputs, scales = plant_samples(seconds)
    inputs = Normalization(scales, np.ones(outputs.shape[1])).inputs(raw_inputs)
    count = len(inputs)
    held_out = (np.arange(count) // BLOCK) % 5 == 4
    train_x, train_y = inputs[~held_out], outputs[~held_out]
    test_x, test_y = inputs[held_out], outputs[held_out]
    chosen = np.linspace(0, len(train_x) - 1, 300).astype(int)
    started = time.perf_counter()
    fit = fit_hyperparameters(train_x[chosen], train_y[chosen])
    fit_seconds = time.perf_counter() - started
    hyperparameters = fit.hyperparameters
    results = {'samples': count, 'fit_seconds_300_samples': fit_seconds,
               'load_average_1min': os.getloadavg()[0]}

    # Accuracy and cost vs M (every training sample offered once, in time order).
    default = SparseConfig()
    rows, accuracy = [], {}
    for capacity in ([50, 100, 200] if quick else [25, 50, 100, 150, 200, 300]):
        model = SparseOnlineGP(hyperparameters, SparseConfig(capacity=capacity))
        update, predict = timed_stream(model, train_x, train_y)
        error = relative_rmse(model, test_x, test_y)
        u, p = summary_us(update[len(update) // 2:]), summary_us(predict[len(predict) // 2:])
        accuracy[capacity] = {'relative_rmse': error.tolist(), 'size': model.size,
                              'update': u, 'predict': p}
        rows.append([capacity, model.size, float(error.max()), float(np.median(error)),
                     u['p50_us'], u['p99_us'], p['p50_us'], p['p99_us']])
    print_table(f'sparse GP vs M ({seconds:.0f} s of plant samples, held-out 200 ms blocks, '
                f'novelty {default.novelty_threshold}, forgetting {default.forgetting_rate})',
                ['M', 'size', 'max rel RMSE', 'median', 'update p50', 'p99', 'predict p50', 'p99'],
                rows)
    exact = ExactGP(hyperparameters, ExactConfig(capacity=len(train_x)))
    for x, y in zip(train_x[::8], train_y[::8]):
        exact.update(x, y)
    exact_error = relative_rmse(exact, test_x, test_y)
    print_table('exact GP on every 8th training sample', ['N', 'max rel RMSE', 'median'],
                [[exact.size, float(exact_error.max()), float(np.median(exact_error))]])
    results['accuracy_vs_capacity'] = accuracy
    results['exact_every_8th'] = {'size': exact.size, 'relative_rmse': exact_error.tolist()}

    # What the controller runs: the default learner with its fit schedule, raw units.
    learner = OnlineLearner(outputs.shape[1], scales, LearnerConfig())
    absorb = []
    clock = time.perf_counter_ns
    for x, y in zip(raw_inputs[~held_out], outputs[~held_out]):
        start = clock()
        learner.absorb(x, y)
        absorb.append(clock() - start)
        if learner.fit_due:
            learner.fit_now()
    q, qd, qdd = np.split(raw_inputs[0], 3)
    learner_predict = summary_us(time_calls_us(lambda: learner.predict(q, qd, qdd), 5000))
    error = learner.predict_batch(raw_inputs[held_out]) - outputs[held_out]
    learner_error = np.sqrt(np.mean(error**2, axis=0)) / np.sqrt(np.mean(outputs[held_out]**2, axis=0))
    absorb_us = summary_us(np.array(absorb[len(absorb) // 2:]) * 1e-3)
    print_table(f'default OnlineLearner, fits at {LearnerConfig().first_fit_after} samples and '
                f'every {LearnerConfig().refit_every}', ['joint', 'held-out RMSE / target RMS'],
                [[j + 1, float(e)] for j, e in enumerate(learner_error)])
    print(f'learner.predict(q, q̇, q̈) p50 {learner_predict["p50_us"]:.1f} µs p99 '
          f'{learner_predict["p99_us"]:.1f} µs; learner.absorb p50 {absorb_us["p50_us"]:.1f} µs '
          f'p99 {absorb_us["p99_us"]:.1f} µs; {learner.counters}')
    results['learner'] = {'relative_rmse': learner_error.tolist(), 'predict': learner_predict,
                          'absorb': absorb_us, 'size': learner.model.size,
                          'fits': learner.counters.fits}

    # The default M on a long stream: per-update cost of the first and last 1,000 updates.
    repeats = 3 if quick else 10
    stream_x, stream_y = np.tile(inputs, (repeats, 1)), np.tile(outputs, (repeats, 1))
    model = SparseOnlineGP(hyperparameters, default)
    update, predict = timed_stream(model, stream_x, stream_y)
    first, last = summary_us(update[1000:2000]), summary_us(update[-1000:])
    hot = {'update': summary_us(update[2000:]), 'predict': summary_us(predict[2000:]),
           'first_1000_updates': first, 'last_1000_updates': last, 'insertions': len(update),
           'size': model.size, 'capacity': model.capacity}
    steady = update[2000:]
    hot['update_p90_us'] = float(np.percentile(steady, 90))
    hot['updates_over_1ms'] = float(np.mean(steady > 1000.0))
    print_table(f'default sparse GP (M = {default.capacity}), {len(update)} samples, '
                f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs',
                ['what', 'p50 µs', 'p99 µs', 'max µs'],
                [['predict, 7 joints, mean', hot['predict']['p50_us'], hot['predict']['p99_us'],
                  hot['predict']['max_us']],
                 ['update', hot['update']['p50_us'], hot['update']['p99_us'], hot['update']['max_us']],
                 ['updates 1000-2000', first['p50_us'], first['p99_us'], first['max_us']],
                 ['last 1000 updates', last['p50_us'], last['p99_us'], last['max_us']]])
    print(f'update p90 {hot["update_p90_us"]:.1f} µs; {100 * hot["updates_over_1ms"]:.2f} % of '
          'updates took > 1 ms (descheduled: a 4 ms scheduler tick when other processes load '
          'the CPUs)')
    print(f'last/first update p50 ratio {last["p50_us"] / first["p50_us"]:.2f}, '
          f'active set {model.size}/{model.capacity}')
    hot['last_over_first_p50'] = last['p50_us'] / first['p50_us']
    results['default'] = hot

    # What the controller runs (LearningSettings: more points than the module's default M).
    controller = LearningSettings().learner_config().sparse
    model = SparseOnlineGP(hyperparameters, controller)
    update, predict = timed_stream(model, stream_x, stream_y)
    figures = {'update': summary_us(update[2000:]), 'predict': summary_us(predict[2000:]),
               'size': model.size, 'capacity': model.capacity,
               'novelty_threshold': controller.novelty_threshold}
    print_table(f"the controller's sparse GP (M = {controller.capacity}, novelty threshold "
                f'{controller.novelty_threshold:g}), the same stream',
                ['what', 'p50 µs', 'p99 µs', 'max µs'],
                [[name, figures[key]['p50_us'], figures[key]['p99_us'], figures[key]['max_us']]
                 for name, key in (('predict, 7 joints, mean', 'predict'), ('update', 'update'))])
    print(f'active set {model.size}/{model.capacity}; the controller updates every '
          f'{LearningSettings().stride} ms')
    results['controller'] = figures

    # Cost against N: exact (grows) vs sparse at the default M (flat).
    rows, curve = [], []
    sizes = [250, 500, 1000] if quick else [250, 500, 1000, 2000]
    stream_x, stream_y = np.tile(inputs, (2, 1)), np.tile(outputs, (2, 1))
    exact = ExactGP(hyperparameters, ExactConfig(capacity=max(sizes) + 100))
    sparse = SparseOnlineGP(hyperparameters, default)
    position = 0
    for size in sizes:
        while exact.size < size:
            exact.update(stream_x[position], stream_y[position])
            sparse.update(stream_x[position], stream_y[position])
            position += 1
        probe = iter(range(position, position + 10_000))

        def exact_update():
            i = next(probe)
            exact.update(stream_x[i], stream_y[i])
            exact.predict(stream_x[i])

        exact_cost = summary_us(time_calls_us(exact_update, repeat=20, warmup=0))
        position = exact.size
        sparse_predict = summary_us(time_calls_us(lambda: sparse.predict(stream_x[position]), 500))
        exact_predict = summary_us(time_calls_us(lambda: exact.predict(stream_x[position]), 200))
        curve.append({'n': size, 'exact_update_and_predict': exact_cost,
                      'exact_predict': exact_predict, 'sparse_predict': sparse_predict})
        rows.append([size, exact_cost['p50_us'], exact_predict['p50_us'], sparse_predict['p50_us']])
    print_table('cost vs N (exact: update + first predict, O(N²); sparse: M fixed)',
                ['N', 'exact update µs', 'exact predict µs', f'sparse predict µs (M={default.capacity})'],
                rows)
    results['cost_vs_n'] = curve
    return results
