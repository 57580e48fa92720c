"""The survey plan's candidate evaluations on several cores: worker processes that each own a share of the
candidate poses (their normal blocks computed and kept there) and mirror the plan's design, replaying every pose
the plan takes, so a candidate's gain is computed where its blocks are. The plan asks for what the one-process
evaluation gives (`survey_plan._Local`), in the same order, so plans are the same for any number of jobs."""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
from collections.abc import Callable, Iterator, Sequence

from arclight.positioning import survey_plan as sp

CHUNK = 256  # candidates a worker computes in one go (and the ownership's grain: chunk c is worker c % jobs's)


class WorkerError(RuntimeError):
    """A worker failed: its exception, as text (the plan cannot go on without its candidates)."""


def usable_jobs(jobs: int, n_candidates: int) -> int:
    """Worker processes worth starting: at most one a chunk, none (the plan's own process) for one job, and
    none where processes cannot be forked (their state is the parent's at the fork)."""
    if "fork" not in mp.get_all_start_methods():  # pragma: no cover - non-Linux
        return 1
    return max(1, min(jobs, -(-n_candidates // CHUNK)))


class Pool:
    """`jobs` forked workers, each owning candidate chunks c with c % jobs equal to its number."""

    def __init__(self, jobs: int, n_candidates: int, blocks_of: Callable[[int], sp.Blocks],
                 design_of: Callable[[dict[str, float]], sp._Design]):
        self.jobs, self.n, self.blocks_of = jobs, n_candidates, blocks_of
        ctx = mp.get_context("fork")
        self.conns: list[multiprocessing.connection.Connection] = []
        self.procs = []
        room = sp.CACHE_BYTES / jobs
        for w in range(jobs):
            mine, theirs = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(theirs, blocks_of, design_of, room), daemon=True,
                            name=f"survey-plan-{w}")
            p.start()
            theirs.close()
            self.conns.append(mine)
            self.procs.append(p)

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers (they exit on the message; any left are terminated)."""
        for c in self.conns:
            try:
                c.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join()
        for c in self.conns:
            c.close()
        self.conns, self.procs = [], []

    def owner(self, k: int) -> int:
        """The worker that owns candidate k."""
        return (k // CHUNK) % self.jobs

    def _chunks(self, w: int) -> list[range]:
        return [range(c * CHUNK, min(self.n, (c + 1) * CHUNK))
                for c in range(w, -(-self.n // CHUNK), self.jobs)]

    def _streamed(self, what: str, done: Callable[[int], None]) -> Iterator:
        """Every candidate's result of `what` in candidate order, each worker streaming its chunks'."""
        for w, c in enumerate(self.conns):
            c.send((what, self._chunks(w)))
        for start in range(0, self.n, CHUNK):
            part = _received(self.conns[self.owner(start)])
            done(len(part))
            yield from part

    def all_blocks(self, done: Callable[[int], None]) -> Iterator[sp.Blocks]:
        """Every candidate's normal blocks in candidate order (each also kept by its owner)."""
        return (sp._unpacked(b) for b in self._streamed("blocks", done))

    def blocks(self, k: int) -> sp.Blocks:
        """Candidate k's normal blocks, computed here (the plan's own design takes them)."""
        return self.blocks_of(k)

    def start(self, limits: dict[str, float], design: sp._Design) -> None:
        """Each worker builds the plan's design (the same as the plan's own `design`: the same prior, limits)."""
        for c in self.conns:
            c.send(("design", limits))
        for c in self.conns:
            _received(c)

    def gains(self, ks: Sequence[int]) -> list[float]:
        """These candidates' gains on the design as it is, each computed by its owner, all at once."""
        by: dict[int, list[int]] = {}
        for k in ks:
            by.setdefault(self.owner(k), []).append(k)
        for w, mine in by.items():
            self.conns[w].send(("gains", mine))
        got = {}
        for w, mine in by.items():
            got.update(zip(mine, _received(self.conns[w]), strict=True))
        return [got[k] for k in ks]

    def add(self, k: int) -> None:
        """Every worker's design takes candidate k, as the plan's did."""
        for c in self.conns:
            c.send(("add", k))
        for c in self.conns:
            _received(c)


def _received(conn: multiprocessing.connection.Connection) -> object:
    """A worker's reply, or its failure raised here."""
    try:
        tag, value = conn.recv()
    except EOFError:
        raise WorkerError("a survey-plan worker ended without a reply (killed, or out of memory?)") from None
    if tag == "error":
        raise WorkerError(f"a survey-plan worker failed: {value}")
    return value


def _serve(conn: multiprocessing.connection.Connection, blocks_of: Callable[[int], sp.Blocks],
           design_of: Callable[[dict[str, float]], sp._Design], room: float) -> None:
    """A worker's loop: its candidates' blocks kept (up to `room` bytes), its design mirroring the plan's."""
    blocks = sp.KeptBlocks(blocks_of, room)
    design = None
    try:
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                return
            if msg[0] == "blocks":
                for r in msg[1]:
                    conn.send(("ok", [blocks.packed(k) for k in r]))
            elif msg[0] == "design":
                design = design_of(msg[1])
                conn.send(("ok", None))
            elif msg[0] == "gains":
                conn.send(("ok", [design.gain(blocks(k)) for k in msg[1]]))
            elif msg[0] == "add":
                design.add(blocks(msg[1]))
                conn.send(("ok", None))
    except (EOFError, KeyboardInterrupt):
        return
    except Exception as exc:  # noqa: BLE001 - sent to the plan, which raises it as WorkerError
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except (BrokenPipeError, OSError):
            pass
