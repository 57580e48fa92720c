"""Site commissioning: every luminaire of a layout into a controller, one after another on each port and
several ports in parallel, with a journal (an interrupted run resumes), a report and the positioning map.

For each controller: identify it (IDENT serial, firmware), choose its luminaire (the one it already holds
if that one is still to do; never overwrite another luminaire unless told), write, SAVE, LOAD and read back,
reset it (DTR, as the Uno's auto-reset) and read back again. Every console line goes with its check, one
line in flight (`arclight.board.link`); any failure is retried on a freshly opened port, and a luminaire is
`verified` only when the settings read back after the reset equal the layout's.

`sim://` ports stand for "connect the next controller": each luminaire gets a new simulated board with its
own EEPROM file (in `sim_dir`), as a technician plugs in the next one.
"""

from __future__ import annotations

import csv
import json
import os
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from arclight.board.link import ConsoleLink, LinkError
from arclight.layout import Layout, Planned, file_settings, layout_map
from arclight.protocol.console import FW_VERSION
from arclight.provisioning import Controller, Provisioner, ProvisionError

REPORT_FIELDS = ("id", "serial", "firmware", "board", "port", "result", "detail", "seconds", "retries",
                 "settings")
DONE = ("verified", "unchanged")  # results after which a controller holds its luminaire, checked
CONTROLLER_FIELDS = ("at", "serial", "firmware", "board", "port", "luminaire", "result", "detail", "seconds",
                     "retries")
RESET_BANNER_S = 3.0  # a reset controller prints its banner within this (optiboot waits ~1 s first)


@dataclass
class Outcome:
    """One controller's run: what it is, which luminaire it got, and how it ended."""

    id: int | None
    serial: str = ""
    firmware: str = ""
    board: str = ""
    port: str = ""
    result: str = "failed"  # verified (written and read back after a reset), unchanged, refused, failed
    detail: str = ""
    seconds: float = 0.0
    retries: int = 0
    settings: dict = field(default_factory=dict)
    at: str = ""  # UTC time the run ended

    def row(self) -> dict[str, object]:
        """The report row (settings as compact JSON)."""
        d = asdict(self)
        d["settings"] = json.dumps(self.settings, separators=(",", ":"))
        return {k: d[k] for k in REPORT_FIELDS}


class Journal:
    """Append-only JSON lines, one per finished controller, fsync'ed: what a rerun must not do again."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()

    def entries(self) -> list[dict]:
        """Every record so far (a torn last line, from a crash mid-write, is ignored)."""
        if not self.path.is_file():
            return []
        out = []
        for line in self.path.read_text(errors="replace").splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out

    def done(self) -> dict[int, dict]:
        """Luminaire ID -> its last record, for the luminaires whose last record is verified or unchanged."""
        last = {e["id"]: e for e in self.entries() if e.get("id") is not None}
        return {i: e for i, e in last.items() if e.get("result") in DONE}

    def append(self, outcome: Outcome) -> None:
        """Record one outcome durably."""
        with self._lock, open(self.path, "a") as f:
            f.write(json.dumps(asdict(outcome), separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())


class _Plan:
    """The luminaires still to do, claimed by the workers one at a time (thread-safe).

    A worker reserves a luminaire before it connects a controller (`reserve`), so no controller is touched
    when every luminaire left is already with another one; a luminaire whose controller failed comes back
    (`finish`) and a waiting worker takes it."""

    def __init__(self, layout: Layout, done: dict[int, dict]) -> None:
        self.layout = layout
        self.done_serial = {e["serial"]: i for i, e in done.items()}
        self.pending = [p for p in layout.luminaires if p.id not in done]
        self._cond = threading.Condition()
        self._reserved = 0  # reservations not yet claimed: always <= len(pending)
        self._busy = 0  # workers with a reservation or a claimed luminaire not yet finished

    def reserve(self) -> bool:
        """Wait until a luminaire is free for the next controller; False when none is left and none can come
        back (every other worker has finished)."""
        with self._cond:
            while len(self.pending) <= self._reserved:
                if self._busy == 0:
                    return False
                self._cond.wait()
            self._reserved += 1
            self._busy += 1
            return True

    def claim(self, holder: Controller, overwrite: bool) -> tuple[Planned | None, str]:
        """The luminaire for this controller (taking this worker's reservation), or (None, why not)."""
        with self._cond:
            self._reserved -= 1
            held = holder.settings.id if holder.saved_slots else None
            mine = self.done_serial.get(holder.serial)
            if mine is not None and self.layout.by_id(mine) is not None:
                return self.layout.by_id(mine), ""  # done before: verify it again
            for p in self.pending:
                if p.id == held:
                    self.pending.remove(p)
                    return p, ""
            if held is not None and not overwrite:
                where = "already commissioned on another controller" if self.layout.by_id(held) else \
                    "not in this layout"
                return None, (f"controller {holder.serial} holds luminaire {held} ({where}): left as it is "
                              "(--overwrite to reuse it)")
            return self.pending.pop(0), ""  # there is one: this worker's reservation

    def finish(self, planned: Planned | None, ok: bool, claimed: bool) -> None:
        """A worker is done with its controller: an unverified luminaire goes back to the queue, first; an
        unclaimed reservation is dropped."""
        with self._cond:
            if not claimed:
                self._reserved -= 1
            if planned is not None and not ok and planned not in self.pending:
                self.pending.insert(0, planned)
            self._busy -= 1
            self._cond.notify_all()


def reset_controller(port: object, link: ConsoleLink) -> bool:
    """Reset the controller as its auto-reset does (a DTR pulse; on the simulated board, an open of its pty)
    and wait for its banner; False when it printed none (a board without auto-reset)."""
    seen = len(link.banners)
    board = getattr(port, "board", None)
    try:
        if board is not None and board.pty:
            os.close(os.open(board.pty, os.O_RDWR | os.O_NOCTTY))
        else:
            port.dtr = False  # type: ignore[attr-defined]
            time.sleep(0.1)
            port.dtr = True  # type: ignore[attr-defined]
    except OSError:
        return False
    return link.wait_banner(RESET_BANNER_S, after=seen)


@dataclass
class Commissioner:
    """Runs a layout onto controllers over `urls` (one worker per URL)."""

    layout: Layout
    urls: list[str]
    journal: Journal
    overwrite: bool = False
    attempts: int = 3
    timeout: float = 2.0
    sim_dir: Path | None = None
    opener: Callable[[str], object] | None = None  # url -> open port (default arclight.board.ports.open_port)
    on_done: Callable[[Outcome], None] | None = None
    limit: int | None = None  # stop after this many controllers (all workers together)
    outcomes: list[Outcome] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._plan = _Plan(self.layout, self.journal.done())
        self._lock = threading.Lock()
        self._next_sim = len(list(self.sim_dir.glob("controller-*.bin"))) if self.sim_dir else 0
        self._started = 0

    @property
    def pending(self) -> list[Planned]:
        """Luminaires not yet commissioned (according to the journal and this run)."""
        return list(self._plan.pending)

    def _open(self, url: str) -> object:
        if self.opener is not None:
            return self.opener(url)
        from arclight.board.ports import open_port

        return open_port(url, timeout=0.05)

    def _controller_url(self, url: str) -> str:
        """sim:// ports: a new simulated controller (its own EEPROM file) for every luminaire."""
        if not url.startswith("sim:") or "eeprom=" in url or self.sim_dir is None:
            return url
        with self._lock:
            self._next_sim += 1
            n = self._next_sim
        sep = "&" if "?" in url else "?"
        return f"{url}{sep}eeprom={self.sim_dir / f'controller-{n:04d}.bin'}&dtr_reset=1"

    def run(self) -> list[Outcome]:
        """All workers until nothing is left (or the limit); returns this run's outcomes."""
        threads = [threading.Thread(target=self._worker, args=(u,), daemon=True) for u in self.urls]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return self.outcomes

    def _take_turn(self) -> bool:
        with self._lock:
            if self.limit is not None and self._started >= self.limit:
                return False
            self._started += 1
            return True

    def _worker(self, url: str) -> None:
        failures = 0  # consecutive controllers that did not end verified: stop this port after `attempts`
        while self._take_turn() and self._plan.reserve():
            controller = self._controller_url(url)
            repeat = controller != url  # a new simulated controller each time; a real port holds one
            outcome, planned, claimed = self._one(controller)
            ok = outcome.result in DONE
            with self._lock:
                self.outcomes.append(outcome)
            self.journal.append(outcome)  # before the luminaire goes back: the journal keeps the order
            self._plan.finish(planned, ok, claimed)
            if self.on_done:
                self.on_done(outcome)
            failures = 0 if ok else failures + 1
            if not repeat or failures >= self.attempts:
                break

    def _one(self, url: str) -> tuple[Outcome, Planned | None, bool]:
        """Commission the controller on `url`: its luminaire written and verified after a reset. Returns the
        outcome, the luminaire it was given (None: none) and whether the plan was asked for one."""
        t0 = time.monotonic()
        out = Outcome(id=None, port=url)
        planned: Planned | None = None
        claimed = False
        wrote = False  # an earlier attempt may have written before it failed: then it is not "unchanged"
        for attempt in range(self.attempts):
            out.retries = attempt
            port = None
            try:
                port = self._open(url)
                link_timeout = self.timeout
                prov = Provisioner(port, timeout=link_timeout)
                prov.link.wait_banner(RESET_BANNER_S)  # opening the port resets it (DTR): let it boot first
                holder = prov.identify()
                out.serial, out.firmware, out.board = holder.serial, holder.firmware, holder.board
                if holder.firmware != FW_VERSION:
                    out.result, out.detail = "refused", (f"firmware {holder.firmware}, this host expects "
                                                         f"{FW_VERSION}: run `arclight flash` first")
                    break
                if not claimed:
                    claimed = True
                    planned, why = self._plan.claim(holder, self.overwrite)
                    if planned is None:
                        out.result, out.detail = "refused", why
                        break
                out.id, out.settings = planned.id, file_settings(planned.settings)
                wrote = wrote or holder.settings != planned.settings
                transcript = prov.apply(planned.settings, overwrite=True, holder=holder)
                if not reset_controller(port, prov.link):
                    raise ProvisionError("no banner after the reset (is the auto-reset working?)")
                after = prov.identify()
                if after.serial != holder.serial or after.settings != planned.settings:
                    raise ProvisionError("after the reset the controller's settings differ from the layout's")
                out.result = "verified" if transcript or wrote else "unchanged"
                out.detail = f"{len(transcript)} lines" if out.result == "verified" else "already held these settings"
                out.retries = attempt + prov.link.resent
                break
            except ProvisionError as exc:
                out.detail = str(exc)
                if "already holds luminaire" in out.detail:
                    out.result = "refused"
                    break
            except LinkError as exc:
                out.detail = str(exc)
            except Exception as exc:  # opening a port (pyserial, the simulated board), or a reply that does not parse
                where = "cannot open" if port is None else f"{type(exc).__name__} talking to"
                out.detail = f"{where} {url}: {exc}"  # kept in the journal; the worker goes on (no traceback)
            finally:
                if port is not None:
                    try:
                        port.close()  # type: ignore[attr-defined]
                    except Exception:  # noqa: S110 (a port that died is closed already)
                        pass
        out.seconds = round(time.monotonic() - t0, 3)
        out.at = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        return out, planned, claimed


def _luminaire_row(planned: Planned, tries: list[dict]) -> dict[str, object]:
    """One luminaire's report row: its last controller's record (or "not started"), with how many controllers
    were tried for it."""
    last = tries[-1] if tries else {"result": "not started", "detail": "no controller tried yet",
                                    "settings": file_settings(planned.settings)}
    row = Outcome(**{**{k: last[k] for k in Outcome.__dataclass_fields__ if k in last}, "id": planned.id}).row()
    row["controllers_tried"] = len(tries)
    return row


def _controller_row(entry: dict) -> dict[str, object]:
    """One controller run as the controllers table shows it: which luminaire it got (`none`), what happened."""
    row = {k: entry.get(k, "") for k in CONTROLLER_FIELDS}
    row["luminaire"] = entry.get("id") if entry.get("id") is not None else "none"
    row["serial"] = entry.get("serial") or "unknown"
    return row


def write_report(outdir: Path, journal: Journal, layout: Layout) -> tuple[Path, Path, Path, Path]:
    """report.csv (one row per luminaire of the layout: its last controller's result), controllers.csv (one
    row per controller run, failed and refused ones with their reason), report.json (both) and the map
    (`map.json`: only the luminaires whose last run ended verified or unchanged)."""
    entries = journal.entries()
    tries: dict[int, list[dict]] = {p.id: [] for p in layout.luminaires}
    for e in entries:
        if e.get("id") in tries:
            tries[e["id"]].append(e)
    rows = [_luminaire_row(p, tries[p.id]) for p in layout.luminaires]
    controllers = [_controller_row(e) for e in entries]
    paths = outdir / "report.csv", outdir / "controllers.csv", outdir / "report.json", outdir / "map.json"
    for path, fields, table in ((paths[0], (*REPORT_FIELDS, "controllers_tried"), rows),
                                (paths[1], CONTROLLER_FIELDS, controllers)):
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(table)
    ok = {r["id"] for r in rows if r["result"] in DONE}
    summary = {"layout": layout.source, "luminaires": len(layout.luminaires), "verified": len(ok),
               "missing": [p.id for p in layout.luminaires if p.id not in ok], "by_luminaire": rows,
               "controllers": controllers}
    paths[2].write_text(json.dumps(summary, indent=1) + "\n")
    paths[3].write_text(json.dumps(layout_map([p for p in layout.luminaires if p.id in ok]), indent=1)
                        + "\n")
    return paths
