"""A throwaway single-node SLURM cluster on this machine, for the cluster-profile test.

Debian's ``slurm-wlm`` and ``munge`` run without systemd or cgroups: munged on a private
key and socket, slurmctld and slurmd as root with ``proctrack/linuxproc`` and ``task/none``,
no accounting (the executor plugin then queries job states with ``squeue``, which keeps
finished jobs for ``MinJobAge`` seconds). Everything lives in one directory except the
configuration, which has to be the default ``/etc/slurm/slurm.conf``: the plugin's job step
drops every ``SLURM_*`` variable, ``SLURM_CONF`` included, before its nested ``srun``.
An existing ``/etc/slurm/slurm.conf`` (a real cluster's) is never touched.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

CONF = Path("/etc/slurm/slurm.conf")
MARKER = "# lemsim test cluster: written by tests/slurm_cluster.py, removed after the test"
DAEMONS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "srun", "sinfo", "scancel")


def missing() -> str | None:
    """Why no cluster can be brought up here, or None."""
    absent = [d for d in DAEMONS if shutil.which(d) is None]
    if absent:
        return f"SLURM is not installed (no {', '.join(absent)}; Debian: slurm-wlm munge)"
    if os.geteuid() != 0:
        return "the test cluster's daemons must run as root"
    if CONF.exists() and MARKER not in CONF.read_text():
        return f"{CONF} belongs to a real cluster; the test will not replace it"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mem_mb() -> int:
    with open("/proc/meminfo") as fh:
        for line in fh:
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) // 1024
    raise RuntimeError("no MemTotal in /proc/meminfo")


def _config(base: Path, node: str) -> str:
    cpus = os.cpu_count() or 1
    # Leave the node some memory of its own; the rules ask for at most 8000 MB.
    mem = max(int(_mem_mb() * 0.8), 1000)
    return "\n".join([
        MARKER,
        "ClusterName=lemsimtest",
        f"SlurmctldHost={node}(127.0.0.1)",
        "SlurmUser=root",
        "SlurmdUser=root",
        f"SlurmctldPort={_free_port()}",
        f"SlurmdPort={_free_port()}",
        "AuthType=auth/munge",
        "CredType=cred/munge",
        f"AuthInfo=socket={base}/munge.socket",
        f"StateSaveLocation={base}/state",
        f"SlurmdSpoolDir={base}/spool",
        f"SlurmctldPidFile={base}/slurmctld.pid",
        f"SlurmdPidFile={base}/slurmd.pid",
        f"SlurmctldLogFile={base}/slurmctld.log",
        f"SlurmdLogFile={base}/slurmd.log",
        f"PlugStackConfig={base}/plugstack.conf",
        "ProctrackType=proctrack/linuxproc",
        "TaskPlugin=task/none",
        "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none",
        "JobCompType=jobcomp/none",
        "SchedulerType=sched/backfill",
        "SelectType=select/cons_tres",
        "SelectTypeParameters=CR_CPU_Memory",
        "ReturnToService=2",
        "MpiDefault=none",
        "SwitchType=switch/none",
        "MinJobAge=600",
        f"NodeName={node} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem} State=UNKNOWN",
        "PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP",
        "",
    ])  # fmt: skip


def _stop(pidfile: Path) -> None:
    try:
        pid = int(pidfile.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    for _ in range(50):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.kill(pid, signal.SIGKILL)


@contextmanager
def cluster(base: Path, timeout: float = 30.0):
    """Bring up munged, slurmctld and slurmd under ``base``; yield the partition's name.

    Raises
    ------
    RuntimeError
        If the node is not idle within ``timeout`` seconds (with the daemons' logs).
    """
    base.mkdir(parents=True, exist_ok=True)
    for sub in ("state", "spool"):
        (base / sub).mkdir(exist_ok=True)
    (base / "plugstack.conf").write_text("")
    key = base / "munge.key"
    key.write_bytes(secrets.token_bytes(1024))
    key.chmod(0o600)
    node = socket.gethostname().split(".")[0]
    CONF.parent.mkdir(parents=True, exist_ok=True)
    CONF.write_text(_config(base, node))
    try:
        subprocess.run(
            ["munged", "--force", f"--key-file={key}", f"--socket={base}/munge.socket",
             f"--pid-file={base}/munged.pid", f"--log-file={base}/munged.log",
             f"--seed-file={base}/munged.seed"],
            check=True, capture_output=True, text=True,
        )  # fmt: skip
        subprocess.run(["slurmctld", "-f", str(CONF)], check=True, capture_output=True)
        subprocess.run(["slurmd", "-f", str(CONF)], check=True, capture_output=True)
        deadline = time.monotonic() + timeout
        state = ""
        while time.monotonic() < deadline:
            proc = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
            state = proc.stdout.strip()
            if state == "idle":
                break
            time.sleep(0.3)
        else:
            logs = "".join((base / f).read_text()[-1500:] for f in ("slurmctld.log", "slurmd.log")
                           if (base / f).exists())  # fmt: skip
            raise RuntimeError(f"the test cluster's node is {state!r}, not idle\n{logs}")
        yield "test"
    finally:
        subprocess.run(["scancel", "--full", "--user", "root"], capture_output=True)
        for daemon in ("slurmd", "slurmctld", "munged"):
            _stop(base / f"{daemon}.pid")
        if CONF.exists() and MARKER in CONF.read_text():
            CONF.unlink()
