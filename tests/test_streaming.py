"""The decode-ahead and write-behind threads of predict.py: order, errors, early stop."""

import threading
import time

import pytest

from advseg.streaming import BackgroundWriter, Prefetch


def test_prefetch_keeps_order_and_reads_ahead_in_another_thread():
    seen = []

    def items():
        for i in range(50):
            seen.append(threading.current_thread().name)
            yield i

    assert list(Prefetch(items(), depth=3)) == list(range(50))
    assert set(seen) != {threading.current_thread().name}  # produced by the background thread


def test_prefetch_raises_the_producers_error_after_the_items_before_it():
    def items():
        yield 1
        yield 2
        raise OSError("frame 3: truncated")

    it = Prefetch(items())
    assert next(it) == 1 and next(it) == 2
    with pytest.raises(OSError, match="frame 3"):
        next(it)


def test_prefetch_close_stops_reading():
    produced = []

    def items():
        for i in range(10_000):
            produced.append(i)
            yield i

    it = Prefetch(items(), depth=2)
    assert next(it) == 0
    it.close()
    n = len(produced)
    time.sleep(0.05)
    assert len(produced) == n < 10


def test_writer_applies_in_order_and_close_waits_for_all():
    out = []
    w = BackgroundWriter(lambda i: (time.sleep(0.001), out.append(i)), depth=2)
    for i in range(30):
        w.submit(i)
    w.close()
    assert out == list(range(30))


def test_writer_error_reaches_the_caller():
    def write(i):
        if i == 2:
            raise ValueError("frame 2 is 10 x 10 px")

    w = BackgroundWriter(write)
    with pytest.raises(ValueError, match="frame 2"):
        for i in range(100):
            w.submit(i)
            time.sleep(0.002)
        w.close()
