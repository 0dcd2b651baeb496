"""The fit worker process (fl_learning.fit_worker): results and errors come back, a death is
reported and survived, and stopping never waits for the worker, whatever it is doing."""

import os
import subprocess
import sys
import textwrap
import time

import pytest

from fl_learning.fit_worker import FitWorker, WorkerDied

# Run as a script (its functions must be importable by the spawned worker): argv = case, flag file.
STOPPING = textwrap.dedent('''
    import gc, os, signal, struct, sys, time
    from multiprocessing.connection import Connection
    from fl_learning.fit_worker import FitWorker, WorkerDied

    def ignore_sigterm():
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    def hang(flag, half_a_result):
        """Optionally write the first half of a 1 MiB result, say so in ``flag``, then hang."""
        if half_a_result:
            connection, = [o for o in gc.get_objects() if isinstance(o, Connection)]
            os.write(connection.fileno(), struct.pack('!i', 1 << 20) + bytes(1 << 19))
        open(flag, 'w').close()
        time.sleep(600)

    if __name__ == '__main__':
        case, flag = sys.argv[1:]
        worker = FitWorker()
        if case == 'ignores SIGTERM':
            worker.submit(ignore_sigterm).result()
        running = worker.submit(hang, flag, case == 'half a result sent')
        while not os.path.exists(flag):
            time.sleep(0.01)
        killed = worker.stop(timeout=0.5)
        sys.exit(10 * isinstance(running.exception(timeout=10), WorkerDied) + killed)
''')


@pytest.mark.parametrize('case, code', [('running', 10), ('half a result sent', 10),
                                        ('ignores SIGTERM', 11)])
def test_stopping_ends_a_call_in_progress_and_the_process_exits(tmp_path, case, code):
    """Exit code 10: the call failed with WorkerDied; +1: the worker had to be killed. The call
    alone would take 600 s; a reader left waiting for the rest of a message would hold the
    interpreter's exit for ever (what ProcessPoolExecutor's manager thread did)."""
    script = tmp_path / 'stopping.py'
    script.write_text(STOPPING)
    started = time.monotonic()
    result = subprocess.run([sys.executable, str(script), case, str(tmp_path / 'flag')],
                            timeout=120, capture_output=True, text=True)
    assert result.returncode == code, result.stderr
    assert time.monotonic() - started < 60.0


def test_results_and_errors_come_back_in_submission_order():
    with FitWorker() as worker:
        futures = [worker.submit(pow, 2, 10), worker.submit(int, 'x'), worker.submit(divmod, 7, 2)]
        assert futures[0].result(timeout=60) == 1024
        with pytest.raises(ValueError, match="invalid literal"):
            futures[1].result(timeout=60)
        assert futures[2].result(timeout=60) == (3, 1)


def test_a_worker_that_dies_fails_its_call_and_the_next_call_starts_a_new_one():
    with FitWorker() as worker:
        error = worker.submit(os._exit, 3).exception(timeout=60)
        assert isinstance(error, WorkerDied) and 'exit code 3' in str(error)
        assert worker.submit(pow, 2, 3).result(timeout=60) == 8
        assert worker.spawned == 2


def test_a_stopped_worker_refuses_calls():
    worker = FitWorker()
    assert worker.stop() is False
    with pytest.raises(RuntimeError, match='stopped'):
        worker.submit(pow, 2, 3)
