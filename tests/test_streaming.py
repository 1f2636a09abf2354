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


def test_overlay_blends_the_mask_as_over_the_whole_frame():
    """The overlay blends only the mask's bounding box: pixel for pixel the whole-frame formula's result."""
    import numpy as np

    from advseg.prediction import overlay

    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (90, 120), dtype=np.uint8)
    mask = np.zeros((90, 120), bool)
    mask[20:31, 40:47] = rng.random((11, 7)) > 0.3
    mask[70, 100] = True
    ref = np.repeat(image[..., None], 3, axis=2)
    ref[mask] = (0.5 * ref[mask] + np.array([0, 0, 127])).astype(np.uint8)
    got = overlay(image, mask, None, False)
    assert np.array_equal(got, ref) and (got != np.repeat(image[..., None], 3, axis=2)).any()
    assert np.array_equal(overlay(image, np.zeros_like(mask), None, False), np.repeat(image[..., None], 3, axis=2))
