"""Core math on the iiwa 7 model: call costs, plant step per integrator, Gramian accuracy, energy drift.

Timings are wall-clock per call (p50/p99 µs, one process, noisy shared machine: compare within a
run). Accuracy figures come from the in-process closed loop (fl_sim.closed_loop) on the default plant
(20 % deviation, friction, rk4) tracking the paper-like sinusoid task, against the plant's ground truth.
"""

import dataclasses

import numpy as np

from bench.common import print_table, summary_us, time_calls_us
from fl_learning.feedback_linearization import fl_torque, learning_target
from fl_learning.gramian import gramian_acceleration
from fl_learning.robot_model import RobotModel
from fl_mpc.reference import SinusoidalReference
from fl_learning.controller import CompensatedFL
from fl_sim.closed_loop import PdTracking, run_closed_loop
from fl_sim.description import iiwa7_urdf
from fl_sim.plant import Plant, PlantConfig

TASK = PdTracking(SinusoidalReference.paper_task())
FALL_POSE = np.array([0.3, 1.2, -0.4, -1.0, 0.5, 0.8, 0.2])


def run(quick: bool) -> dict:
    nominal = RobotModel.from_urdf_string(iiwa7_urdf())
    repeat = 300 if quick else 3000
    results = {'calls': time_calls(nominal, repeat),
               'plant_step': time_plant_steps(nominal, repeat // 3),
               'gramian_accuracy': gramian_accuracy(nominal, 500 if quick else 3000),
               'energy': energy_drift(nominal, 2.0 if quick else 10.0)}
    return results


def time_calls(nominal: RobotModel, repeat: int) -> dict:
    rng = np.random.default_rng(0)
    q, qd, qdd, f = rng.uniform(-1, 1, (4, 7))
    q_next, qd_next = q + 1e-3 * qd, qd + 1e-3 * qdd
    batch = rng.uniform(-1, 1, (4, 1000, 7))
    calls = {
        'mass_matrix': lambda: nominal.mass_matrix(q),
        'nonlinear_effects': lambda: nominal.nonlinear_effects(q, qd),
        'inverse_dynamics': lambda: nominal.inverse_dynamics(q, qd, qdd),
        'forward_dynamics': lambda: nominal.forward_dynamics(q, qd, f),
        'tip_position': lambda: nominal.tip_position(q),
        'fl_torque': lambda: fl_torque(nominal, q, qd, qdd, f),
        'learning_target': lambda: learning_target(nominal, q, qdd, qdd, f),
        'gramian_acceleration (7,)': lambda: gramian_acceleration(q, qd, q_next, qd_next, 1e-3),
        'gramian_acceleration (1000, 7)': lambda: gramian_acceleration(*batch, 1e-3),
    }
    figures = {name: summary_us(time_calls_us(call, repeat)) for name, call in calls.items()}
    print_table('call cost [µs]', ['call', 'p50', 'p99'],
                [[name, s['p50_us'], s['p99_us']] for name, s in figures.items()])
    return figures


def time_plant_steps(nominal: RobotModel, repeat: int) -> dict:
    figures = {}
    for label, config in (('zoh_exact', PlantConfig(integrator='zoh_exact')),
                          (f'rk4 x{PlantConfig().substeps}', PlantConfig()),
                          (f'rk4 x{PlantConfig().substeps}, no friction', PlantConfig(friction_enabled=False))):
        q0, qd0, _ = TASK.reference.sample(0.0)
        plant = Plant(nominal, dataclasses.replace(config, initial_q=q0, initial_qd=qd0))
        hold = nominal.nonlinear_effects(q0, np.zeros(7))
        step = summary_us(time_calls_us(lambda: plant.step(hold), repeat, warmup=20))
        loop_plant = Plant(nominal, dataclasses.replace(config, initial_q=q0, initial_qd=qd0))
        run_closed_loop(loop_plant, CompensatedFL(nominal), None, TASK, 20)
        loop = summary_us(time_calls_us(lambda: run_closed_loop(loop_plant, CompensatedFL(nominal), None, TASK, 1), repeat, warmup=20))
        figures[label] = {'plant_step': step, 'closed_loop_step': loop}
    print_table('plant step and full in-process closed-loop step [µs]',
                ['integrator', 'plant p50', 'plant p99', 'loop p50', 'loop p99'],
                [[label, f['plant_step']['p50_us'], f['plant_step']['p99_us'], f['closed_loop_step']['p50_us'],
                  f['closed_loop_step']['p99_us']] for label, f in figures.items()])
    base = figures['zoh_exact']['plant_step']['p50_us']
    for label, f in figures.items():
        f['plant_step_ratio_to_zoh_exact'] = f['plant_step']['p50_us'] / base
    return figures


def gramian_accuracy(nominal: RobotModel, steps: int) -> dict:
    figures = {}
    rows = []
    for integrator in ('zoh_exact', 'rk4'):
        q0, qd0, _ = TASK.reference.sample(0.0)
        plant = Plant(nominal, PlantConfig(integrator=integrator, initial_q=q0, initial_qd=qd0))
        log = run_closed_loop(plant, CompensatedFL(nominal), None, TASK, steps)
        to_mean = np.abs(log.qdd_gramian - log.qdd_mean)
        to_start = np.abs(log.qdd_gramian - log.qdd_start)
        error = log.target - log.mismatch_torque
        per_step = np.linalg.norm(error, axis=1) / np.linalg.norm(log.mismatch_torque, axis=1)
        per_joint = np.sqrt(np.mean(error**2, axis=0) / np.mean(log.mismatch_torque**2, axis=0))
        figures[integrator] = {
            'steps': steps,
            'qdd_gramian_minus_mean_max': float(to_mean.max()),
            'qdd_gramian_minus_start_median': float(np.median(to_start)),
            'qdd_gramian_minus_start_p99': float(np.percentile(to_start, 99)),
            'qdd_gramian_minus_start_max': float(to_start.max()),
            'plain_fl_acceleration_error_rms': float(np.sqrt(np.mean((log.qdd_start - log.qdd_desired)**2))),
            'mismatch_rms_per_joint': np.sqrt(np.mean(log.mismatch_torque**2, axis=0)).tolist(),
            'target_error_rms_per_joint': np.sqrt(np.mean(error**2, axis=0)).tolist(),
            'target_error_ratio_per_joint': per_joint.tolist(),
            'target_error_ratio_step_median': float(np.median(per_step)),
            'target_error_ratio_step_p99': float(np.percentile(per_step, 99)),
        }
        f = figures[integrator]
        rows.append([integrator, f['qdd_gramian_minus_mean_max'], f['qdd_gramian_minus_start_median'],
                     f['qdd_gramian_minus_start_p99'], f['plain_fl_acceleration_error_rms'],
                     f['target_error_ratio_step_median'], f['target_error_ratio_step_p99'], per_joint.max()])
    print_table(f'Gramian estimate vs ground truth ({steps} steps, 20 % deviation + friction) '
                '[rad/s², ratios of |Y − mismatch| to |mismatch|]',
                ['integrator', '|q̈g−q̈mean| max', '|q̈g−q̈(tk)| p50', '|q̈g−q̈(tk)| p99', '|q̈−q̈d| rms',
                 'Y err p50', 'Y err p99', 'Y err rms/jnt max'], rows)
    return figures


def energy_drift(nominal: RobotModel, seconds: float) -> dict:
    figures = {}
    for label, friction in (('no friction', False), ('friction', True)):
        plant = Plant(nominal, PlantConfig(friction_enabled=friction, initial_q=FALL_POSE))
        model = plant.true_model
        energy = [model.kinetic_energy(plant.q, plant.qd) + model.potential_energy(plant.q)]
        for _ in range(round(seconds / plant.config.period)):
            plant.step(np.zeros(7))
            energy.append(model.kinetic_energy(plant.q, plant.qd) + model.potential_energy(plant.q))
        energy = np.array(energy)
        figures[label] = {'seconds': seconds, 'initial_J': float(energy[0]), 'final_J': float(energy[-1]),
                          'max_abs_drift_relative': float(np.abs(energy - energy[0]).max() / abs(energy[0])),
                          'largest_step_increase_J': float(np.diff(energy).max())}
    print_table(f'free fall, τ = 0, {seconds:g} s, rk4 x{PlantConfig().substeps}',
                ['case', 'E(0) [J]', 'E(end) [J]', 'max|E−E(0)|/E(0)', 'max ΔE per step [J]'],
                [[label, f['initial_J'], f['final_J'], f['max_abs_drift_relative'], f['largest_step_increase_J']]
                 for label, f in figures.items()])
    return figures
