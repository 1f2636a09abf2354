"""Threads that keep decoding and video writing off the network's path (``predict.py`` in real time).

OpenCV's decoder and encoder release the GIL, so on a small CPU the next frame is decoded and the
last overlay encoded while the network runs on the current one. Both helpers hand exceptions from
their thread to the caller, keep frame order, and bound their queues (memory stays constant).
"""

from __future__ import annotations

import queue
import threading
from typing import Any, Callable, Iterable, Iterator

_END = object()


class Prefetch(Iterator):
    """Iterate ``items`` in a background thread, ``depth`` items ahead."""

    def __init__(self, items: Iterable[Any], depth: int = 4):
        self._q: queue.Queue = queue.Queue(maxsize=max(1, depth))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(iter(items),), daemon=True)
        self._thread.start()

    def _put(self, item: Any) -> bool:
        while not self._stop.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self, it: Iterator[Any]) -> None:
        try:
            for item in it:
                if not self._put(("item", item)):
                    return
        except BaseException as e:  # handed to the consumer, raised there
            self._put(("error", e))
            return
        self._put(("end", _END))

    def __next__(self) -> Any:
        kind, value = self._q.get()
        if kind == "item":
            return value
        self._stop.set()
        if kind == "error":
            raise value
        raise StopIteration

    def close(self) -> None:
        """Stop the thread early (the rest of ``items`` is not read)."""
        self._stop.set()
        self._thread.join(timeout=5)


class BackgroundWriter:
    """Apply ``write(*args)`` to each submitted item in one background thread, in order.

    ``close()`` waits for everything submitted; an exception raised by ``write`` is re-raised by the
    next ``submit`` or by ``close``.
    """

    def __init__(self, write: Callable[..., None], depth: int = 8):
        self._write = write
        self._q: queue.Queue = queue.Queue(maxsize=max(1, depth))
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _END:
                return
            if self._error is None:
                try:
                    self._write(*item)
                except BaseException as e:
                    self._error = e

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def submit(self, *args: Any) -> None:
        self._raise()
        self._q.put(args)

    def close(self) -> None:
        self._q.put(_END)
        self._thread.join()
        self._raise()
