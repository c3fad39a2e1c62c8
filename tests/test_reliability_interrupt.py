"""Reliability: Ctrl-C leaves finished results readable and no partial file.

Ctrl-C in a terminal sends SIGINT to the whole foreground process group (the command *and*
its sweep workers), so the tests start the command in its own session and signal the group.

* default run: an interrupted ``drake-crane plan`` (inside the optimizer) exits 130 with one
  line on stderr, no traceback, and leaves no plan, no temporary file and no IPOPT log; an
  interrupted robustness sweep (two spawn workers) keeps ``runs.jsonl`` with whole lines only.
* slow: the same for a whole ``drake-crane study`` (planning + tuning take ~1 min first).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pydrake.solvers import MathematicalProgram

from drake_crane.cli import _sigint_watch
from drake_crane.files import check_output_path, save_plan, write_text_atomic
from drake_crane.scenario import scenario_from_text

from crane_test_data import make_plan
from test_reliability_cli import OPEN_FLOOR

BIN = Path(sys.executable).parent


def _interrupt_when(proc: subprocess.Popen, ready, timeout: float) -> None:
    began = time.monotonic()
    while not ready():
        assert proc.poll() is None, f"finished before it could be interrupted: {proc.communicate()}"
        assert time.monotonic() - began < timeout, "never reached the point to interrupt"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
    os.killpg(proc.pid, signal.SIGCONT)  # for a ready() that stopped it there (no-op otherwise)


def _run_interrupted(command: list[str], ready, timeout: float, wait: float, **popen) -> tuple:
    """Start ``command`` in its own session, Ctrl-C its group once ``ready(proc)`` holds; returns
    (process, stdout, stderr) after it exited (killed if it did not within ``wait`` s)."""
    popen.setdefault("stdout", subprocess.PIPE)
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, start_new_session=True, **popen)
    try:
        _interrupt_when(proc, lambda: ready(proc), timeout=timeout)
        stdout, stderr = proc.communicate(timeout=wait)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, stdout, stderr


def test_interrupted_plan_exits_130_and_leaves_nothing(tmp_path, tmp_path_factory):
    scenario = tmp_path / "three.yaml"
    scenario.write_text(scenario_from_text(OPEN_FLOOR).source_text.replace(
        "obstacles: []", "obstacles:\n  - {name: wall, x: [0.16, 0.19], y: [0.0, 0.6], z: [-0.75, -0.38]}"))
    out = tmp_path / "plan.npz"
    private_tmp = tmp_path / "tmp"  # the solver's log goes to TMPDIR (not shared with others)
    private_tmp.mkdir()
    env = dict(os.environ, PYTHONUNBUFFERED="1", TMPDIR=str(private_tmp))
    # stdout goes to a file (read after the exit), not a pipe: nothing the command prints can
    # block it, and a command that hangs fails on the timeout instead of blocking the suite.
    printed = tmp_path_factory.mktemp("stdout") / "plan.out"

    def in_the_optimizer(proc) -> bool:
        """Whether the command is stopped inside a solve: an IPOPT log of it exists (IPOPT makes
        it as the solve starts, the planner removes it as the solve ends). Stopped there, the
        Ctrl-C lands there on any machine (the solves after the guess take ~0.6 s in all)."""
        if not any(private_tmp.glob("drake_crane_ipopt_*.log")):
            return False
        os.killpg(proc.pid, signal.SIGSTOP)
        if any(private_tmp.glob("drake_crane_ipopt_*.log")):
            return True
        os.killpg(proc.pid, signal.SIGCONT)  # that solve ended meanwhile: wait for the next one
        return False

    with open(printed, "w") as sink:
        proc, _, stderr = _run_interrupted([str(BIN / "drake-crane"), "plan", str(scenario), "-o", str(out)],
                                           in_the_optimizer, timeout=120, wait=60, env=env, stdout=sink)
    stdout = printed.read_text()
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.strip().splitlines()[-1] == "drake-crane plan: interrupted; finished results are kept"
    assert "Traceback" not in stderr
    assert "wrote" not in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["three.yaml", "tmp"]  # no plan, no .tmp
    assert list(private_tmp.iterdir()) == []  # the solver's log file was removed too


class _PressesCtrlC:
    """A number whose conversion receives a Ctrl-C (as a SIGINT arriving mid-call would)."""

    def __float__(self) -> float:
        signal.raise_signal(signal.SIGINT)
        return 1.0


def test_a_ctrl_c_that_a_drake_binding_swallows_is_still_seen():
    """The way the interrupted plan above once exited 1 on a fresh machine: a SIGINT while
    pybind11 converts a Drake call's arguments (the planner building its next stage) becomes a
    TypeError. The command line's watch still sees it, so ``main`` reports 130."""
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "x")
    with _sigint_watch() as seen:
        assert not seen()
        with pytest.raises((TypeError, KeyboardInterrupt)):  # TypeError with the pybind11 of drake 1.x
            prog.AddBoundingBoxConstraint(_PressesCtrlC(), 2.0, x)
        assert seen()
        assert seen()  # asking again does not forget it
    prog.AddBoundingBoxConstraint(0.0, 2.0, x)  # no interrupt left pending
    with _sigint_watch() as seen:
        assert not seen()  # a new watch starts clean


def test_a_ctrl_c_just_after_a_file_is_made_leaves_nothing(tmp_path, monkeypatch):
    """A Ctrl-C taken the moment a result's temporary file (or the writability probe of
    ``--output``) has been created, before the code that made it has its name: nothing is
    left in the folder."""
    made = []
    real_open = os.open

    def open_then_ctrl_c(path, *args, **kwargs):
        os.close(real_open(path, *args, **kwargs))
        made.append(Path(path))
        raise KeyboardInterrupt  # what a SIGINT arriving right after the call raises

    monkeypatch.setattr(os, "open", open_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(tmp_path / "runs.json", "[]\n")
    with pytest.raises(KeyboardInterrupt):
        check_output_path(tmp_path / "plan.npz")
    monkeypatch.undo()
    assert [p.parent for p in made] == [tmp_path, tmp_path]  # both files were made ...
    assert list(tmp_path.iterdir()) == []  # ... and removed


SWEEP_DRIVER = textwrap.dedent("""
    import sys
    from pathlib import Path
    from drake_crane.files import load_plan
    from drake_crane.scenario import load_scenario
    from drake_crane.simulation.controller import PIGains
    from drake_crane.study import run_sweep
    scenario = load_scenario(sys.argv[1])
    plans = {"CM": Path(sys.argv[2]), "SM": Path(sys.argv[3])}
    try:
        run_sweep(scenario, plans, PIGains(), int(sys.argv[4]), jobs=2, log_path=Path(sys.argv[5]),
                  progress=False)
    except KeyboardInterrupt:
        sys.exit(130)
""")


def _check_jsonl(path: Path, expect_at_least: int) -> list[dict]:
    text = path.read_text()
    assert text.endswith("\n"), "a partial last line"
    rows = [json.loads(line) for line in text.splitlines()]  # every line is a whole JSON row
    assert len(rows) >= expect_at_least
    for r in rows:
        assert r["model"] in ("CM", "SM", "NFM") and 0.02 <= r["variation"] <= 1.5 + 1e-12
    return rows


def test_interrupted_sweep_keeps_whole_lines_and_no_worker_tracebacks(tmp_path):
    scenario = tmp_path / "open.yaml"
    scenario.write_text(OPEN_FLOOR)
    s = scenario_from_text(OPEN_FLOOR)
    cm = save_plan(tmp_path / "cm.npz", make_plan(s, duration=2.0, dt=0.02, model="CM"))
    sm = save_plan(tmp_path / "sm.npz", make_plan(s, duration=2.0, dt=0.02, model="SM"))
    log = tmp_path / "runs.jsonl"
    runs = 40  # 80 simulations: far more than can finish before the signal
    proc, stdout, stderr = _run_interrupted(
        [sys.executable, "-c", SWEEP_DRIVER, str(scenario), str(cm), str(sm), str(runs), str(log)],
        lambda _: log.exists() and log.read_text().count("\n") >= 2, timeout=180, wait=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr  # workers too
    rows = _check_jsonl(log, 2)
    assert len(rows) < 2 * runs


@pytest.mark.slow
def test_interrupted_study_exits_130_with_readable_runs(tmp_path):
    scenario = tmp_path / "open.yaml"
    scenario.write_text(OPEN_FLOOR)
    out = tmp_path / "study"
    log = out / "runs.jsonl"  # one log for the whole study
    proc, stdout, stderr = _run_interrupted(
        [str(BIN / "drake-crane"), "study", str(scenario), "-o", str(out), "--runs", "30", "--jobs", "2"],
        lambda _: log.exists() and log.read_text().count("\n") >= 3, timeout=900, wait=120)
    assert proc.returncode == 130, stderr[-3000:]
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == "drake-crane study: interrupted; finished results are kept"
    rows = _check_jsonl(log, 3)
    assert len(rows) < 3 * 30
    assert not (out / "runs.csv").exists()  # the study did not pretend to finish
    leftovers = [p for p in out.rglob("*.tmp")]
    assert leftovers == []


def test_a_silent_hang_times_out_instead_of_blocking(tmp_path):
    """The helper's own guard: a command that never reaches the point to interrupt (and prints
    nothing) fails the test after ``timeout`` instead of hanging the suite."""
    printed = tmp_path / "out.txt"
    with open(printed, "w") as sink, pytest.raises(AssertionError, match="never reached the point"):
        _run_interrupted([sys.executable, "-c", "import time; time.sleep(600)"],
                         lambda _: "guess:" in printed.read_text(), timeout=2.0, wait=10, stdout=sink)


# Ctrl-C while the loop thread is busy and a blocking call of distributed has not started:
# ``distributed.utils.sync`` then schedules its ``cancel`` ahead of the call, and ``cancel``
# reads the call's ``future`` before it exists (a NameError logged with a traceback by
# tornado; it made the sweep test above fail about once in five runs).
SYNC_RACE_DRIVER = textwrap.dedent(r"""
    import asyncio, json, logging, signal, sys, threading
    from tornado.ioloop import IOLoop
    from distributed.utils import sync
    from drake_crane.study.engine import dask_client

    records = []

    class Capture(logging.Handler):
        def emit(self, record):
            records.append(type(record.exc_info[1]).__name__ if record.exc_info else record.getMessage())

    logging.getLogger("tornado.application").addHandler(Capture())
    holder, started = {}, threading.Event()

    def run():
        asyncio.set_event_loop(asyncio.new_event_loop())
        holder["loop"] = IOLoop.current()
        started.set()
        holder["loop"].start()

    threading.Thread(target=run, daemon=True).start()
    started.wait()

    async def work():
        await asyncio.sleep(0.01)

    def race():
        interrupted, drained = threading.Event(), threading.Event()
        holder["loop"].add_callback(lambda: interrupted.wait(60))  # the loop is busy until the Ctrl-C
        main = threading.main_thread().ident
        threading.Timer(0.3, lambda: signal.pthread_kill(main, signal.SIGINT)).start()
        try:
            sync(holder["loop"], work)
        except KeyboardInterrupt:
            interrupted.set()
            holder["loop"].add_callback(drained.set)  # queued after the call and its cancel
            drained.wait(60)
            return
        raise SystemExit("not interrupted")

    if sys.argv[1] == "study":
        with dask_client(jobs=1):
            race()
    else:
        race()
    print(json.dumps(records))
""")


@pytest.mark.parametrize("inside, expected", [("bare", ["NameError"]), ("study", [])])
def test_the_sync_cancel_race_of_distributed_is_not_logged_by_a_study(inside, expected):
    """Bare, the race logs distributed's NameError (so the reproduction is real); inside the
    study's Dask client (``engine.dask_client``) nothing reaches stderr."""
    out = subprocess.run([sys.executable, "-c", SYNC_RACE_DRIVER, inside], capture_output=True, text=True,
                         timeout=120, cwd=str(Path(__file__).parent))
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == expected, out.stderr
    if inside == "study":
        assert "Traceback" not in out.stderr and "NameError" not in out.stderr, out.stderr


# Ctrl-C while the sweep's workers are busy: the study shuts its local cluster down, and a
# worker with a stream to the study's process in use logs distributed's error with a
# traceback: "Failed to communicate with scheduler during heartbeat" for a heartbeat in
# flight, "failed during get data" for a result it was sending (each made the sweep test
# above fail about once in ten runs). Reproduced deterministically: the worker's heartbeat
# and a data transfer meet streams that are closed.
CLOSED_STREAMS_DRIVER = textwrap.dedent(r"""
    import json, logging, sys
    import distributed
    from distributed.comm.core import CommClosedError
    from drake_crane.study.engine import dask_client

    def closed(what):
        return CommClosedError(f"in <TCP (closed) {what}>: Stream is closed")

    class ClosedScheduler:  # the worker's scheduler RPC once the scheduler closed its end
        def __getattr__(self, op):
            async def call(**kwargs):
                raise closed(f"ConnectionPool.{op}")
            return call

    class ClosedPeer:  # a peer that took the data and closed before answering
        peer_address = "tcp://127.0.0.1:1"
        async def write(self, msg, serializers=None):
            return 0
        async def read(self, deserializers=None):
            raise closed("get data")
        def abort(self):
            pass

    async def on_closed_streams(dask_worker):
        rpc = dask_worker.scheduler
        dask_worker.scheduler = ClosedScheduler()
        try:
            await dask_worker.heartbeat()
        finally:
            dask_worker.scheduler = rpc
        try:
            await dask_worker.get_data(ClosedPeer(), keys=[], who="tcp://127.0.0.1:1")
        except OSError:
            pass
        return "both"

    if sys.argv[1] == "study":
        with dask_client(jobs=1) as client:
            out = client.run(on_closed_streams)
    else:  # the same local cluster without the study's worker plugin
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                      dashboard_address=":0", silence_logs=logging.ERROR,
                                      memory_limit=0) as cluster, distributed.Client(cluster) as client:
            out = client.run(on_closed_streams)
    print(json.dumps(sorted(out.values())))
""")


@pytest.mark.parametrize("inside", ["bare", "study"])
def test_errors_about_streams_the_shutdown_closed_are_not_logged_by_a_study(inside):
    """Bare, the worker logs both of distributed's errors (so the reproduction is real); on
    the study's local cluster (``engine.dask_client``) nothing reaches stderr."""
    out = subprocess.run([sys.executable, "-c", CLOSED_STREAMS_DRIVER, inside], capture_output=True, text=True,
                         timeout=120, cwd=str(Path(__file__).parent))
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == ["both"], out.stderr
    for message in ("Failed to communicate with scheduler during heartbeat", "failed during get data"):
        assert (message in out.stderr) == (inside == "bare"), out.stderr
    if inside == "study":
        assert "Traceback" not in out.stderr, out.stderr
