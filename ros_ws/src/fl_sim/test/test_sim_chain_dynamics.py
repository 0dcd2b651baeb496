"""Compiled ABA and RNEA of a serial chain equal Pinocchio's on several arms; other joints are refused."""

import numpy as np
import pinocchio as pin
import pytest

from fl_learning.robot_model import example_robot_urdf_path
from fl_sim.chain_dynamics import SerialChain, UnsupportedModel
from fl_sim.payload import Payload, with_payload
from fl_sim.true_model import perturbed_model

STATES = 50
TOLERANCE = 1e-12  # relative to the largest entry of Pinocchio's result


def panda_arm() -> pin.Model:
    """The Panda of example-robot-data with its two finger joints locked: a 7-joint chain."""
    model = pin.buildModelFromUrdf(str(example_robot_urdf_path('panda_description/urdf/panda.urdf')))
    fingers = [model.getJointId(name) for name in model.names if 'finger' in name]
    return pin.buildReducedModel(model, fingers, pin.neutral(model))


def mixed_chain(seed: int = 0) -> pin.Model:
    """Every joint kind the compiled dynamics implement, at random placements, with random links,
    armature and a gravity that is not along z."""
    rng = np.random.default_rng(seed)

    def unit():
        axis = rng.normal(size=3)
        return axis / np.linalg.norm(axis)

    kinds = [pin.JointModelRX(), pin.JointModelRevoluteUnaligned(*unit()), pin.JointModelPZ(),
             pin.JointModelRY(), pin.JointModelPrismaticUnaligned(*unit()), pin.JointModelPX(),
             pin.JointModelRZ(), pin.JointModelPY()]
    model, parent = pin.Model(), 0
    for index, kind in enumerate(kinds):
        placement = pin.SE3(pin.exp3(rng.uniform(-2, 2, 3)), rng.uniform(-0.3, 0.3, 3))
        parent = model.addJoint(parent, kind, placement, f'joint{index}')
        spread = rng.normal(size=(3, 3)) * 0.1
        second_moment = spread @ spread.T  # Σ ⪰ 0 makes a physically consistent I_c = tr(Σ) 𝟙 − Σ
        model.appendBodyToJoint(parent, pin.Inertia(rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3),
                                                    np.trace(second_moment) * np.eye(3) - second_moment),
                                pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.05, model.nv)
    model.gravity = pin.Motion(np.array([1.0, -2.0, -9.5]), np.zeros(3))
    return model


def arms(iiwa, ur5) -> dict:
    perturbed = perturbed_model(iiwa, 0.2, np.random.default_rng(3))
    payload = Payload(mass=2.0, com=np.array([0.02, 0.0, 0.05]), inertia=np.diag([3e-3, 3e-3, 2e-3]))
    return {
        'iiwa': iiwa.model,
        'iiwa perturbed': perturbed.model,
        'iiwa perturbed with payload': with_payload(perturbed, payload).model,
        'ur5': ur5.model,
        'panda arm': panda_arm(),
        'mixed chain': mixed_chain(),
    }


@pytest.mark.parametrize('name', ['iiwa', 'iiwa perturbed', 'iiwa perturbed with payload', 'ur5',
                                  'panda arm', 'mixed chain'])
def test_aba_and_rnea_equal_pinocchio_on_random_states(iiwa, ur5, name):
    model = arms(iiwa, ur5)[name]
    data, chain = model.createData(), SerialChain.from_model(model)
    rng = np.random.default_rng(1)
    worst_aba = worst_rnea = 0.0
    for _ in range(STATES):
        q, qd = rng.uniform(-np.pi, np.pi, model.nq), rng.uniform(-3, 3, model.nv)
        tau = rng.uniform(-50, 50, model.nv)
        expected = pin.aba(model, data, q, qd, tau).copy()
        worst_aba = max(worst_aba, np.abs(chain.forward_dynamics(q, qd, tau) - expected).max()
                        / np.abs(expected).max())
        qdd = rng.uniform(-20, 20, model.nv)
        expected = pin.rnea(model, data, q, qd, qdd).copy()
        worst_rnea = max(worst_rnea, np.abs(chain.inverse_dynamics(q, qd, qdd) - expected).max()
                         / np.abs(expected).max())
    print(f'{name}: worst relative difference to Pinocchio: ABA {worst_aba:.1e}, RNEA {worst_rnea:.1e}')
    assert worst_aba <= TOLERANCE
    assert worst_rnea <= TOLERANCE


def test_the_chain_is_a_snapshot_of_the_model_it_was_built_from(iiwa):
    model = iiwa.model.copy()
    chain = SerialChain.from_model(model)
    q, qd, tau = np.full(7, 0.4), np.full(7, 0.2), np.ones(7)
    before = chain.forward_dynamics(q, qd, tau)
    model.inertias[3] = pin.Inertia(10.0, np.zeros(3), np.eye(3))
    np.testing.assert_array_equal(chain.forward_dynamics(q, qd, tau), before)
    assert np.abs(SerialChain.from_model(model).forward_dynamics(q, qd, tau) - before).max() > 1e-3


def test_joints_the_compiled_dynamics_lack_are_refused():
    continuous = pin.Model()
    continuous.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), 'wheel')
    with pytest.raises(UnsupportedModel, match='not a chain of 1-DoF joints'):
        SerialChain.from_model(continuous)
    spherical = pin.Model()
    spherical.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), 'ball')
    with pytest.raises(UnsupportedModel, match='not a chain of 1-DoF joints'):
        SerialChain.from_model(spherical)
    helical = pin.Model()
    helical.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), 'screw')
    with pytest.raises(UnsupportedModel, match='JointModelHZ'):
        SerialChain.from_model(helical)
    branching = pin.buildModelFromUrdf(str(example_robot_urdf_path('panda_description/urdf/panda.urdf')))
    with pytest.raises(UnsupportedModel, match='is not the 9-th link of a chain'):
        SerialChain.from_model(branching)
    with pytest.raises(UnsupportedModel, match='not a chain'):
        SerialChain.from_model(pin.Model())
