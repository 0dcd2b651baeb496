"""Reference tasks for graph tests."""

from fl_mpc.reference import SinusoidalReference


def gentle_task() -> dict:
    """The reference parameters of the paper's task at a tenth of its amplitudes."""
    paper = SinusoidalReference.paper_task()
    return {'task': 'sinusoid', 'initial': paper.initial.tolist(),
            'amplitude': (0.1 * paper.amplitude).tolist(), 'frequency': paper.frequency.tolist()}
