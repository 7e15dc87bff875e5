"""Independent pieces of plan-eval's work (candidate tasks, each task's episodes) spread over
forked processes, in order.

A worker is a fork of the process that asks: whatever the work reads (the dataset, the arm,
the loaded networks, the tuned baselines) is set up once before and inherited, and every
piece depends on its own inputs only, so the results are those of the serial loop.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

import torch

T = TypeVar("T")
R = TypeVar("R")


def _init(threads: int) -> None:
    torch.set_num_threads(threads)  # the parent's count: the same arithmetic as serially


def forked_imap(fn: Callable[[T], R], items: Iterable[T], workers: int) -> Iterator[R]:
    """``map(fn, items)``, lazily and in order; with ``workers`` > 1 (and more than one item)
    over that many forked processes, one item at a time each. ``fn`` must be a module-level
    function (it is sent by name)."""
    items = list(items)
    if workers <= 1 or len(items) <= 1:
        yield from map(fn, items)
        return
    if "fork" not in multiprocessing.get_all_start_methods():
        raise ValueError("plan-eval: workers > 1 needs the fork start method (Linux, macOS)")
    ctx = multiprocessing.get_context("fork")
    n = min(int(workers), len(items))
    with ctx.Pool(n, initializer=_init, initargs=(torch.get_num_threads(),)) as pool:
        yield from pool.imap(fn, items)
