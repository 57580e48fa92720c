"""Run a per-sample function over many samples on every core, with a progress bar; reproducible because
each sample seeds its own generator from (seed, index)."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable

from tqdm import tqdm


def default_jobs() -> int:
    """Number of worker processes: every core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


def run_parallel(
    fn: Callable[[int], dict], indices: Iterable[int], jobs: int | None = None, desc: str = "", progress: bool = True
) -> list[dict]:
    """fn(index) for every index, in order; `jobs` processes (1 = in this process)."""
    idx = list(indices)
    jobs = default_jobs() if jobs is None else max(1, jobs)
    bar = tqdm(total=len(idx), desc=desc, disable=not progress, unit="sample", mininterval=0.5)
    out: list[dict] = []
    try:
        if jobs == 1 or len(idx) < 4:
            for i in idx:
                out.append(fn(i))
                bar.update()
        else:
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
            chunk = max(1, min(64, len(idx) // (jobs * 8)))
            with ctx.Pool(jobs) as pool:
                for r in pool.imap(fn, idx, chunksize=chunk):
                    out.append(r)
                    bar.update()
                pool.close()  # the workers end on their own; the with's terminate() then only reaps them
                pool.join()
    finally:
        bar.close()
    return out
