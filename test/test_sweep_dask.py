"""``apf-multi sweep --scheduler``: a real Dask cluster on 127.0.0.1, started by the tests.

A ``dask scheduler`` and ``dask worker`` processes (their own sessions, every port chosen
free at run time by the OS, every server on loopback), and the sweep as a user runs it:
rows equal to a local run's, a worker killed mid-sweep, the scheduler killed (the sweep
ends cleanly, and resumes against a new one), an unreachable scheduler, Ctrl-C.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from distributed import Client
from test_sweep import ctrl_c_default

import apf_multi
from apf_multi.sweep import COLUMNS, SweepSpec, read_results, run_sweep

CLI = [sys.executable, "-m", "apf_multi.cli", "sweep"]
DASK_CLI = str(Path(sys.executable).with_name("dask"))  # what a user runs: `dask scheduler`
DASK = [DASK_CLI, "scheduler"]
WORKER = [DASK_CLI, "worker"]
# every server on loopback: the comm port, and the HTTP port that serves /health even
# without a dashboard (it would listen on all interfaces by default)
LOOPBACK = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0", "--no-dashboard"]

# 2 families x 3 strategies x 8 seeds = 48 runs; on two workers: 6 chunks of 8 seeds,
# each long enough (~1-4 s) to be caught mid-run
FAMILIES, STRATEGIES, SEEDS = "door,clutter", "none,paper,vortex_follow", 8
TOTAL = 2 * 3 * SEEDS
pytestmark = pytest.mark.timeout(300)


@dataclass
class Cluster:
    """A scheduler and its workers, each a process group of its own."""

    folder: Path
    address: str = ""
    scheduler: subprocess.Popen | None = None
    workers: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start_scheduler(self) -> None:
        info = self.folder / "scheduler.json"
        info.unlink(missing_ok=True)  # a killed scheduler leaves its own behind
        self.scheduler = _spawn([*DASK, *LOOPBACK, "--port", "0", "--scheduler-file",
                                 str(info)], self.folder / "scheduler.log")
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip().endswith("}"):
            if self.scheduler.poll() is not None or time.monotonic() > deadline:
                pytest.fail("no scheduler: " + (self.folder / "scheduler.log").read_text())
            time.sleep(0.1)
        self.address = json.loads(info.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")

    def start_worker(self, name: str, env: dict[str, str] | None = None) -> None:
        self.workers[name] = _spawn(
            [*WORKER, self.address, *LOOPBACK, "--nthreads", "1", "--nworkers", "1",
             "--name", name, "--local-directory", str(self.folder / name),
             "--death-timeout", "20"], self.folder / f"{name}.log", env)

    def client(self) -> Client:
        return Client(self.address, timeout=30, set_as_default=False)

    def wait_for_workers(self, count: int) -> None:
        with self.client() as client:
            client.wait_for_workers(count, timeout=90)

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL a process and its children (a worker's nanny and its worker process)."""
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def stop(self) -> None:
        for proc in [*self.workers.values(), self.scheduler]:
            if proc is not None:
                self.kill(proc)


def _spawn(cmd: list[str], log: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    with log.open("w") as fh:
        return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, env=env)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    """A scheduler with two workers, ``w1`` and ``w2``; everything killed afterwards."""
    made = Cluster(tmp_path / "cluster")
    made.folder.mkdir()
    try:
        made.start_scheduler()
        made.start_worker("w1")
        made.start_worker("w2")
        made.wait_for_workers(2)
        yield made
    finally:
        made.stop()


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, ...]]:
    """The reference: the same sweep on one local process, every column but wall_time."""
    out = tmp_path_factory.mktemp("local") / "res"
    result = run_sweep(SweepSpec(tuple(FAMILIES.split(",")), tuple(STRATEGIES.split(",")),
                                 SEEDS, out, workers=1))
    assert result.status == "complete" and result.rows == TOTAL
    return table(out)


def table(out: Path) -> list[tuple[str, ...]]:
    with (out / "results.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == COLUMNS
    return sorted(tuple(v for c, v in r.items() if c != "wall_time") for r in rows)


def keys(out: Path) -> list[tuple[str, ...]]:
    return [(r["family"], r["n"], r["strategy"], r["seed"])
            for r in read_results(out / "results.csv")]


def sweep_args(out: Path, address: str) -> list[str]:
    return [*CLI, FAMILIES, "--strategies", STRATEGIES, "--seeds", str(SEEDS),
            "--out", str(out), "--scheduler", address]


def start_sweep(out: Path, address: str) -> subprocess.Popen:
    return subprocess.Popen(sweep_args(out, address), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=ctrl_c_default)


def wait_for_rows(proc: subprocess.Popen, out: Path, count: int = 1) -> int:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if (out / "results.csv").exists():
            have = len(read_results(out / "results.csv"))
            if have >= count:
                return have
        if proc.poll() is not None:
            pytest.fail(f"sweep ended early: {proc.communicate()[1]}")
        time.sleep(0.05)
    pytest.fail("no results within 120 s")


def finish(proc: subprocess.Popen, timeout: float = 180) -> str:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    return err


def seeds_of(task_key: str) -> tuple[str, str, str, list[str]]:
    """(family, n, strategy, seeds) of a chunk's task key ``apf-sweep-TOKEN-LABEL``."""
    family, n, strategy, seeds = task_key.split("-", 3)[3].rsplit("-", 3)
    first, count = seeds.removeprefix("s").split("+")
    return family, n.removeprefix("n"), strategy, [
        str(s) for s in range(int(first), int(first) + int(count))]


# ---------------------------------------------------------------------------------------


def test_cluster_rows_equal_local_rows(cluster, tmp_path, local_rows):
    out = tmp_path / "res"
    proc = subprocess.run(sweep_args(out, cluster.address), capture_output=True, text=True,
                          timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert f"{TOTAL} runs to do (0 already" in proc.stderr
    assert f"Dask cluster at {cluster.address}" in proc.stderr
    assert table(out) == local_rows
    assert len(set(keys(out))) == TOTAL
    failed = sorted(f"{f}_n{n}_{s}_s{seed}.yaml" for f, n, s, seed, ok, *_ in local_rows
                    if ok == "0")
    assert sorted(p.name for p in (out / "failures").glob("*.yaml")) == failed
    assert "## door (n = 2)" in (out / "results.md").read_text()
    with cluster.client() as client:  # both workers took part
        executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(executed) == 2 and all(count > 0 for count in executed.values()), executed


def test_a_worker_killed_mid_sweep_costs_only_its_retried_runs(cluster, tmp_path, local_rows):
    out = tmp_path / "res"
    proc = start_sweep(out, cluster.address)
    try:
        wait_for_rows(proc, out)
        with cluster.client() as client:
            victim = next(a for a, w in client.scheduler_info()["workers"].items()
                          if w["name"] == "w1")
            deadline = time.monotonic() + 60
            while not (running := client.processing(workers=[victim])[victim]):
                assert time.monotonic() < deadline, "w1 never ran a chunk"
                time.sleep(0.01)
            before = len(read_results(out / "results.csv"))
            cluster.kill(cluster.workers["w1"])  # mid-chunk: the chunk was running on it
            deadline = time.monotonic() + 60
            while victim in client.scheduler_info()["workers"]:
                assert time.monotonic() < deadline, "the scheduler never saw w1 die"
                time.sleep(0.1)
        assert before < TOTAL
        err = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    final = keys(out)
    assert len(final) == TOTAL and len(set(final)) == TOTAL  # no row lost, none twice
    assert table(out) == local_rows
    for key in running:  # the runs the dead worker had under way were run again elsewhere
        family, n, strategy, seeds = seeds_of(key)
        assert all(final.count((family, n, strategy, s)) == 1 for s in seeds), key


def test_scheduler_killed_ends_cleanly_and_resumes_on_a_new_one(cluster, tmp_path,
                                                                  local_rows):
    out = tmp_path / "res"
    proc = start_sweep(out, cluster.address)
    try:
        wait_for_rows(proc, out)
        assert cluster.scheduler is not None
        cluster.kill(cluster.scheduler)
        killed = time.monotonic()
        err = finish(proc, timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert time.monotonic() - killed < 40
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    lines = [line for line in err.replace("\r", "\n").splitlines()
             if line.startswith("sweep: ")]
    assert len(lines) == 2 and "lost the Dask scheduler" in lines[1], err
    assert "run the same command again" in lines[1]
    kept = keys(out)
    assert 1 <= len(kept) < TOTAL and len(set(kept)) == len(kept)
    assert f"{len(kept)} runs kept" in lines[1]
    assert (out / "results.md").exists()

    for proc_ in cluster.workers.values():  # a new cluster: new scheduler, new workers
        cluster.kill(proc_)
    cluster.workers.clear()
    old = cluster.address
    cluster.start_scheduler()
    assert cluster.address != old
    cluster.start_worker("w3")
    cluster.start_worker("w4")
    cluster.wait_for_workers(2)
    again = subprocess.run(sweep_args(out, cluster.address), capture_output=True, text=True,
                           timeout=240)
    assert again.returncode == 0, again.stderr
    assert f"{TOTAL - len(kept)} runs to do ({len(kept)} already" in again.stderr
    final = keys(out)
    assert len(final) == TOTAL and len(set(final)) == TOTAL
    assert set(kept) <= set(final)
    assert table(out) == local_rows


def test_ctrl_c_on_a_cluster_keeps_what_finished(cluster, tmp_path):
    out = tmp_path / "res"
    proc = start_sweep(out, cluster.address)
    try:
        wait_for_rows(proc, out)
        proc.send_signal(signal.SIGINT)
        err = finish(proc, timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "resume" in err and "Traceback" not in err
    kept = keys(out)
    assert 1 <= len(kept) < TOTAL and len(set(kept)) == len(kept)
    with cluster.client() as client:  # nothing of the sweep left running on the cluster
        deadline = time.monotonic() + 30
        while any(client.processing().values()):
            assert time.monotonic() < deadline, client.processing()
            time.sleep(0.1)


def test_a_worker_with_other_code_is_refused_by_address(tmp_path):
    """A host with another apf_multi (here a copy with one file edited) could give other
    rows: the sweep refuses to start, naming the worker."""
    copy = tmp_path / "other" / "apf_multi"
    shutil.copytree(Path(apf_multi.__file__).parent, copy,
                    ignore=shutil.ignore_patterns("__pycache__"))
    with (copy / "core" / "fields.py").open("a") as fh:
        fh.write("# another version\n")
    cluster = Cluster(tmp_path / "cluster")
    cluster.folder.mkdir()
    try:
        cluster.start_scheduler()
        cluster.start_worker("other", env={**os.environ, "PYTHONPATH": str(copy.parent)})
        cluster.wait_for_workers(1)
        with cluster.client() as client:
            (address,) = client.scheduler_info()["workers"]
        proc = subprocess.run(sweep_args(tmp_path / "res", cluster.address),
                              capture_output=True, text=True, timeout=120)
    finally:
        cluster.stop()
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"apf-multi: error: Dask worker(s) {address} run other apf_multi code or numpy than "
        "this machine: install the same version on every host"]
    assert not read_results(tmp_path / "res" / "results.csv")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    address = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    began = time.monotonic()
    proc = subprocess.run([*CLI, "door", "--seeds", "2", "--out", str(tmp_path / "res"),
                           "--scheduler", address], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    (line,) = proc.stderr.splitlines()  # one line; distributed's own reason in brackets
    assert line.startswith(
        f"apf-multi: error: cannot reach the Dask scheduler at {address} within 10 s (")
    assert time.monotonic() - began < 60
    assert not (tmp_path / "res" / "results.csv").exists() or not read_results(
        tmp_path / "res" / "results.csv")


@pytest.mark.parametrize("address", ["garbage", "tcp://127.0.0.1", "http://127.0.0.1:8786"])
def test_a_malformed_scheduler_address_is_refused(tmp_path, address):
    proc = subprocess.run([*CLI, "door", "--seeds", "2", "--out", str(tmp_path / "res"),
                           "--scheduler", address], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1
    assert "is not a Dask scheduler address" in proc.stderr


def test_workers_and_scheduler_together_are_refused(tmp_path):
    proc = subprocess.run([*CLI, "door", "--seeds", "2", "--out", str(tmp_path / "res"),
                           "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--workers is for local runs" in proc.stderr
