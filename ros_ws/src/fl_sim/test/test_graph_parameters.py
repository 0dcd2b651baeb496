"""The per-node parameters fl_graph derives from its options."""

from fl_sim.graph import GraphOptions, node_parameters


def test_the_dataset_makes_the_samples_of_the_learners_stride():
    """A learner learning from every 20th sample gets those only; a dataset set apart keeps its
    own."""
    assert node_parameters(GraphOptions(parameters={'learner': {'learn_stride': 20}})
                           )['dataset']['learn_stride'] == 20
    chosen = node_parameters(GraphOptions(parameters={'learner': {'learn_stride': 20},
                                                      'dataset': {'learn_stride': 5}}))
    assert chosen['dataset']['learn_stride'] == 5
    assert 'learn_stride' not in node_parameters(GraphOptions())['dataset']   # node default
