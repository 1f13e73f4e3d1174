"""A Ctrl-C that lands in a finalizer is not lost while a chain samples (sample._interrupt_guard).

Python prints and drops an exception raised inside ``__del__`` (and weakref callbacks);
the compilers under pm.sample run many, and a SIGINT delivered there used to let the chain
sample to the end and the run finish (seen in CI: exit 3 instead of 130).
"""

import os
import signal

import pytest

from bayesaero.bayes.sample import _interrupt_guard


class _SignalsInFinalizer:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        # The handler runs at the next bytecode, still inside __del__: its
        # KeyboardInterrupt is "ignored" by the interpreter.
        for _ in range(1000):
            pass


# The dropped exception is what is tested: pytest would report it as unraisable.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_swallowed_interrupt_is_raised_when_the_block_ends():
    done = []
    with pytest.raises(KeyboardInterrupt, match="chain 1 interrupted"):
        with _interrupt_guard("chain 1"):
            _SignalsInFinalizer()  # deleted at once: the SIGINT is swallowed
            done.append(True)  # ... so the block goes on, like the sampler did
    assert done == [True]


def test_ordinary_interrupt_propagates_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with _interrupt_guard("chain 0"):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
    assert signal.getsignal(signal.SIGINT) is before


def test_no_interrupt_no_exception():
    with _interrupt_guard("chain 0"):
        x = 1
    assert x == 1
