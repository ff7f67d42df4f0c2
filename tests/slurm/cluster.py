"""A real one-node Slurm cluster for tests, built from Debian's ``slurm-wlm`` and ``munge`` packages.

Everything the cluster needs (munge key and socket, ``slurm.conf``, state and spool folders, pid and log files)
lives in a base folder given by the caller, and the daemons listen on free TCP ports on 127.0.0.1, so the
machine's own Slurm or munge setup is neither used nor touched. The daemons run in the foreground as child
processes of the test, which makes stopping them reliable.

Typical use::

    reason = why_not_available()
    if reason:
        pytest.skip(reason)
    with SlurmCluster(tmp_path) as cluster:
        subprocess.run(["sbatch", "--wrap", "true"], env={**os.environ, **cluster.env}, check=True)
        cluster.wait_no_jobs(timeout=30)
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path
from types import TracebackType
from typing import Callable

_DAEMONS = ("munged", "slurmctld", "slurmd")
_CLIENTS = ("sbatch", "sinfo", "squeue", "scancel")
# Daemons live in /usr/sbin, which is not always on a test runner's PATH.
_SEARCH_PATH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/usr/bin"])


def _which(name: str) -> str | None:
    return shutil.which(name, path=_SEARCH_PATH)


def why_not_available() -> str | None:
    """Say why a cluster cannot be started here (a reason for ``pytest.skip``), or None when it can.

    The daemons must run as root (slurmd launches jobs, munged runs with ``--force``), and all binaries must exist.
    """
    missing = [name for name in _DAEMONS + _CLIENTS if _which(name) is None]
    if missing:
        return f"Slurm/munge binaries not found: {', '.join(missing)}"
    if os.geteuid() != 0:
        return "a test Slurm cluster needs root (slurmd and munged run as root)"
    return None


def _free_ports(count: int) -> list[int]:
    """Ports free on 127.0.0.1 right now; all sockets are held open together so the ports differ."""
    sockets = []
    try:
        for _ in range(count):
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.bind(("127.0.0.1", 0))
            sockets.append(sock)
        return [sock.getsockname()[1] for sock in sockets]
    finally:
        for sock in sockets:
            sock.close()


def _tail(path: Path, lines: int = 25) -> str:
    try:
        text = path.read_text(errors="replace").splitlines()
    except FileNotFoundError:
        return "(no file)"
    return "\n".join(text[-lines:]) or "(empty)"


class SlurmCluster:
    """One slurmctld and one slurmd (plus their munged) on this machine, with one default partition.

    ``env`` holds what a client (sbatch, squeue, ...) needs to reach this cluster; merge it into the environment
    of the commands under test. ``start()`` returns once the node is idle; ``stop()`` cancels all jobs and ends
    every process of the cluster, jobs included.
    """

    def __init__(self, base: Path, cpus: int = 2) -> None:
        self.base = Path(base)
        self.cpus = cpus
        # slurmd identifies itself by the short hostname, so the node must be named after it.
        self.node = socket.gethostname().split(".")[0]
        self.partition = "test"
        self.conf = self.base / "slurm.conf"
        self.munge_socket = self.base / "munge" / "munge.socket"
        if len(str(self.munge_socket)) > 100:  # AF_UNIX paths are limited to 108 bytes
            raise ValueError(f"base folder path too long for a munge socket: {self.munge_socket}")
        self.env: dict[str, str] = {"SLURM_CONF": str(self.conf)}
        self._procs: dict[str, subprocess.Popen[bytes]] = {}

    # -- setup -------------------------------------------------------------------------------------------------

    def _write_files(self) -> None:
        """Create the folders, a fresh munge key and slurm.conf in ``base``."""
        for sub in ("munge", "state", "spool", "log", "run"):
            (self.base / sub).mkdir(parents=True, exist_ok=True)
        key = self.base / "munge" / "munge.key"
        if not key.exists():
            key.write_bytes(os.urandom(1024))
            key.chmod(0o400)
        ctld_port, slurmd_port = _free_ports(2)
        log, run = self.base / "log", self.base / "run"
        auth_info = f"socket={self.munge_socket}"
        self.conf.write_text(
            "\n".join(
                [
                    "ClusterName=grainlabtest",
                    f"SlurmctldHost={self.node}(127.0.0.1)",
                    f"SlurmctldPort={ctld_port}",
                    f"SlurmdPort={slurmd_port}",
                    "SlurmUser=root",
                    "SlurmdUser=root",
                    "AuthType=auth/munge",
                    f"AuthInfo={auth_info}",
                    "CredType=cred/munge",
                    f"StateSaveLocation={self.base / 'state'}",
                    f"SlurmdSpoolDir={self.base / 'spool'}",
                    f"SlurmctldPidFile={run / 'slurmctld.pid'}",
                    f"SlurmdPidFile={run / 'slurmd.pid'}",
                    f"SlurmctldLogFile={log / 'slurmctld.log'}",
                    f"SlurmdLogFile={log / 'slurmd.log'}",
                    "SlurmctldDebug=info",
                    "SlurmdDebug=info",
                    # No cgroups: they are unavailable or shared in containers.
                    "ProctrackType=proctrack/linuxproc",
                    "TaskPlugin=task/none",
                    "JobAcctGatherType=jobacct_gather/none",
                    "AccountingStorageType=accounting_storage/none",
                    "JobCompType=jobcomp/none",
                    "SelectType=select/cons_tres",
                    "SelectTypeParameters=CR_CPU",
                    "MpiDefault=none",
                    "SwitchType=switch/none",
                    # Debian's default /usr/bin/mail is not installed.
                    "MailProg=/bin/true",
                    "ReturnToService=2",
                    # Short timers so that tests do not wait on Slurm's production defaults.
                    "SchedulerType=sched/backfill",
                    "SchedulerParameters=sched_interval=1,bf_interval=1,batch_sched_delay=0",
                    "MinJobAge=60",
                    "KillWait=2",
                    "InactiveLimit=0",
                    "SlurmctldTimeout=10",
                    "SlurmdTimeout=30",
                    "MessageTimeout=10",
                    f"NodeName={self.node} NodeAddr=127.0.0.1 CPUs={self.cpus} RealMemory=4000 State=UNKNOWN",
                    f"PartitionName={self.partition} Nodes={self.node} Default=YES MaxTime=INFINITE State=UP",
                    "",
                ]
            )
        )

    def _spawn(self, name: str, args: list[str]) -> None:
        """Start one daemon in the foreground, its stdout and stderr going to ``log/<name>.out``."""
        with open(self.base / "log" / f"{name}.out", "ab") as out:
            self._procs[name] = subprocess.Popen(
                [_which(name) or name, *args],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                env={**os.environ, **self.env},
                start_new_session=True,  # keeps the test's Ctrl-C away from the daemons; stop() ends them
            )

    def _logs(self) -> str:
        parts = []
        for path in sorted((self.base / "log").glob("*")):
            parts.append(f"--- {path.name} ---\n{_tail(path)}")
        return "\n".join(parts)

    def _fail(self, what: str) -> None:
        logs = self._logs()
        self.stop()
        raise RuntimeError(f"test Slurm cluster: {what}\n{logs}")

    def _wait_for(self, what: str, ready: Callable[[], bool], timeout: float) -> None:
        """Poll ``ready()`` until true; fail with the logs if a daemon died or ``timeout`` passed."""
        deadline = time.monotonic() + timeout
        while not ready():
            dead = [name for name, proc in self._procs.items() if proc.poll() is not None]
            if dead:
                self._fail(f"{', '.join(dead)} exited while waiting for {what}")
            if time.monotonic() > deadline:
                self._fail(f"timed out after {timeout:.0f} s waiting for {what}")
            time.sleep(0.3)

    def start(self, timeout: float = 60) -> SlurmCluster:
        """Start munged, slurmctld and slurmd, and return once ``sinfo`` shows the node idle."""
        self._write_files()
        munge = self.base / "munge"
        self._spawn(
            "munged",
            [
                "--foreground",
                "--force",  # accept running as root and our folder's permissions
                f"--socket={self.munge_socket}",
                f"--key-file={munge / 'munge.key'}",
                f"--pid-file={munge / 'munged.pid'}",
                f"--log-file={self.base / 'log' / 'munged.log'}",
                f"--seed-file={munge / 'munged.seed'}",
            ],
        )
        self._wait_for("the munge socket", self.munge_socket.exists, timeout)
        self._spawn("slurmctld", ["-D", "-f", str(self.conf)])
        self._spawn("slurmd", ["-D", "-f", str(self.conf), "-N", self.node])
        self._wait_for(f"node {self.node} to be idle", lambda: self._node_state() == "idle", timeout)
        return self

    # -- queries -----------------------------------------------------------------------------------------------

    def run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        """Run a Slurm client command (e.g. ``run("sbatch", "--wrap", "true")``) against this cluster."""
        return subprocess.run(
            [_which(args[0]) or args[0], *args[1:]],
            env={**os.environ, **self.env},
            capture_output=True,
            text=True,
            check=check,
            timeout=30,
        )

    def _node_state(self) -> str:
        result = self.run("sinfo", "--noheader", "--Node", f"--nodes={self.node}", "--format=%T", check=False)
        return result.stdout.strip() if result.returncode == 0 else ""

    def jobs(self, finished: bool = False) -> list[dict]:
        """The jobs squeue knows, one dict per job or array task, for assertions.

        Keys: ``id`` (squeue's id, ``"12"`` or ``"12_1"``), ``job_id`` (int, unique per array task),
        ``array_job_id`` and ``array_task_id`` (int, or None outside arrays), ``state`` (e.g. ``"RUNNING"``),
        ``name``. Finished jobs are listed only with ``finished=True``, and only for ``MinJobAge`` (60 s).
        """
        args = ["squeue", "--noheader", "--array", "--format=%i|%A|%F|%K|%T|%j"]
        if finished:
            args.append("--states=all")
        jobs = []
        for line in self.run(*args).stdout.splitlines():
            # The name comes last because it may itself contain "|".
            job, job_id, array_job, task, state, name = line.split("|", 5)
            in_array = task not in ("N/A", "")
            jobs.append(
                {
                    "id": job,
                    "job_id": int(job_id),
                    "array_job_id": int(array_job) if in_array else None,
                    "array_task_id": int(task) if in_array else None,
                    "state": state,
                    "name": name,
                }
            )
        return jobs

    def cancel_all(self) -> None:
        """scancel every job: a running one gets SIGTERM, then SIGKILL after KillWait."""
        self.run("scancel", "--user=root", check=False)

    def wait_no_jobs(self, timeout: float) -> None:
        """Wait until no job is pending, running or completing; raise TimeoutError with the queue if not."""
        deadline = time.monotonic() + timeout
        while jobs := self.jobs():
            if time.monotonic() > deadline:
                raise TimeoutError(f"Slurm jobs still queued after {timeout} s: {jobs}")
            time.sleep(0.3)

    # -- teardown ----------------------------------------------------------------------------------------------

    def _cluster_pids(self) -> list[int]:
        """Leftovers of this cluster's jobs: slurmstepd and job processes, which detach from slurmd.

        They are recognised by this cluster's SLURM_CONF in their environment, and by being Slurm processes or
        job processes (SLURM_JOB_ID set), so that the caller's own processes are spared.
        """
        marker = f"SLURM_CONF={self.conf}".encode()
        pids = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            try:
                environ = (entry / "environ").read_bytes().split(b"\0")
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:  # gone, or not readable
                continue
            in_job = any(var.startswith(b"SLURM_JOB_ID=") for var in environ)
            if marker in environ and (in_job or cmdline.startswith(b"slurm")):
                pids.append(int(entry.name))
        return pids

    @staticmethod
    def _kill(pids: list[int], sig: int) -> None:
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass

    def stop(self) -> None:
        """Cancel all jobs, then end the daemons and anything left of the jobs (SIGTERM, then SIGKILL).

        Safe to call twice, and after a failed ``start()``.
        """
        # Noted now, while job steps are alive and recognisable, to wait below until they are gone.
        watched = set(self._cluster_pids())
        if self._procs.get("slurmctld") and self._procs["slurmctld"].poll() is None:
            try:
                self.run("scancel", "--user=root", check=False)
                self.wait_no_jobs(timeout=10)
            except (TimeoutError, subprocess.SubprocessError):
                pass  # killed below anyway
        procs = list(self._procs.values())
        self._kill([proc.pid for proc in procs if proc.poll() is None], signal.SIGTERM)
        deadline = time.monotonic() + 10
        for proc in procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._procs.clear()
        leftovers = self._cluster_pids()
        self._kill(leftovers, signal.SIGKILL)
        # Wait until they are gone, zombies included (init reaps them), so that nothing shows in ps afterwards.
        watched.update(leftovers)
        deadline = time.monotonic() + 5
        while watched and time.monotonic() < deadline:
            watched = {pid for pid in watched if Path(f"/proc/{pid}").exists()}
            time.sleep(0.1)

    def __enter__(self) -> SlurmCluster:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
