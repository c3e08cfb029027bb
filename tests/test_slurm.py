"""The cluster profile on a real one-node Slurm (slurm-wlm + munge, started here in a tmp dir):
the tiny workflow submitted through snakemake-executor-plugin-slurm writes the same bytes as a
local run. tests/run.sh installs slurm-wlm and munge; without them this test fails, it does not skip."""
import os
import pwd
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from conftest import GENERATED_TARGETS, SNAKEMAKE, output_hashes, workflow_config

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.workflow  # the slow tier (pyproject.toml markers)
DAEMONS = ["munged", "slurmctld", "slurmd"]
CLIENTS = ["sinfo", "sbatch", "srun", "squeue", "scancel"]
TARGETS = GENERATED_TARGETS  # those of the local run it is compared with
NODE_CPUS = 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _binary(name: str) -> str:
    for folder in (None, "/usr/sbin", "/sbin"):
        path = shutil.which(name, path=folder)
        if path:
            return path
    pytest.fail(f"{name} not found: install Debian's slurm-wlm and munge (`apt-get install slurm-wlm munge`, "
                "as tests/run.sh does)")


def _slurm_conf(d: Path, host: str) -> str:
    return f"""ClusterName=panogentest
SlurmctldHost={host}
SlurmctldPort={_free_port()}
SlurmdPort={_free_port()}
SlurmUser={pwd.getpwuid(os.getuid()).pw_name}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={d}/munge-run/munge.socket
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
# the node is what this file says, whatever the machine has (no drain for a smaller CI box)
SlurmdParameters=config_overrides
NodeName={host} CPUs={NODE_CPUS} RealMemory=4000 State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    """A running one-node cluster; yields the environment its clients need. Stops it afterwards."""
    paths = {name: _binary(name) for name in DAEMONS + CLIENTS}
    d = tmp_path_factory.mktemp("slurm")
    for sub in ("munge-key", "munge-run", "state", "spool", "log", "bin"):
        (d / sub).mkdir()
    (d / "munge-key").chmod(0o700)
    (d / "munge-run").chmod(0o755)  # clients must reach the socket
    key = d / "munge-key" / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o600)
    host = socket.gethostname().split(".")[0]
    conf = d / "slurm.conf"
    conf.write_text(_slurm_conf(d, host))
    # snakemake-executor-plugin-slurm-jobstep drops SLURM_CONF (with every SLURM_* variable) before
    # its nested srun; real clusters keep slurm.conf in /etc/slurm. This cluster's lives here, so
    # an srun first on PATH puts it back.
    (d / "bin" / "srun").write_text(f"#!/bin/sh\nSLURM_CONF={conf} exec {paths['srun']} \"$@\"\n")
    (d / "bin" / "srun").chmod(0o755)
    env = {**os.environ, "SLURM_CONF": str(conf), "PATH": f"{d / 'bin'}:{os.environ['PATH']}"}
    procs = []

    def start(*cmd):
        log = open(d / "log" / f"{Path(cmd[0]).name}.out", "w")
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True))

    def logs():
        return "\n".join(f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted((d / "log").iterdir()))

    try:
        start(paths["munged"], "-F", "--force", f"--socket={d}/munge-run/munge.socket", f"--key-file={key}",
              f"--log-file={d}/log/munged.log", f"--pid-file={d}/munge-run/munged.pid",
              f"--seed-file={d}/munge-run/munged.seed")
        for _ in range(50):
            if (d / "munge-run" / "munge.socket").exists():
                break
            time.sleep(0.1)
        start(paths["slurmctld"], "-D")
        start(paths["slurmd"], "-D")
        state = ""
        for _ in range(120):
            sinfo = subprocess.run([paths["sinfo"], "-h", "-o", "%T"], env=env, capture_output=True, text=True)
            state = sinfo.stdout.strip()
            if state == "idle":
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"the test cluster's node did not become idle (sinfo: {state!r} {sinfo.stderr!r})\n{logs()}")
        yield env
    finally:
        subprocess.run([paths["scancel"], "--full", "--partition", "debug"], env=env, capture_output=True)
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def _test_profile(folder: Path) -> Path:
    """profiles/slurm as it is, with its memory requests cut to the test node's 4 GB."""
    p = yaml.safe_load((ROOT / "profiles" / "slurm" / "config.yaml").read_text())
    p["set-resources"] = {rule: {**r, "mem_mb": 500} for rule, r in p["set-resources"].items()}
    p["default-resources"] = {**p["default-resources"], "mem_mb": 500}
    p["latency-wait"] = 5  # one node: outputs are there at once
    folder.mkdir()
    (folder / "config.yaml").write_text(yaml.safe_dump(p))
    return folder


def test_tiny_workflow_on_slurm_matches_a_local_run(slurm, tmp_path, test_config, tiny_bases, generated_run):
    cluster = workflow_config(tmp_path / "slurm", test_config, tiny_bases)
    # the world as the local run wrote it (a cluster's users bring their Matterport3D folder): Slurm runs
    # every stage after it, and the bytes compared below are the whole run's, world included
    shutil.copytree(generated_run[0].parent / "generated_only" / "data", tmp_path / "slurm" / "data")
    profile = _test_profile(tmp_path / "profile")
    logdir = tmp_path / "slurm_logs"
    run = subprocess.run([*SNAKEMAKE, *TARGETS, "--profile", str(profile), "--configfile", str(cluster),
                          "--slurm-no-account", "--slurm-status-command", "squeue",
                          "--slurm-init-seconds-before-status-checks", "2",
                          "--slurm-logdir", str(logdir), "--slurm-keep-successful-logs"],
                         cwd=ROOT, env=slurm, capture_output=True, text=True)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-4000:]

    # Every job went through sbatch, one submission per job or per group job (profile `groups`:
    # up to group-components jobs of a grouped rule in one submission).
    table = out.split("Job stats:", 1)[1].split("\n\n", 1)[0].splitlines()[3:]
    counts = {r[0]: int(r[1]) for r in map(str.split, table) if len(r) == 2 and r[0] not in ("total", *TARGETS)}
    assert counts["generate"] == len(test_config["generate"]["sets"]) and counts["panoramas"] > 1
    profile_cfg = yaml.safe_load((profile / "config.yaml").read_text())
    per_group = profile_cfg["group-components"]
    groups = profile_cfg["groups"]
    expected = sum(-(-n // per_group[groups[rule]]) if rule in groups else n for rule, n in counts.items())
    assert out.count("has been submitted with SLURM jobid") == expected < sum(counts.values())
    assert {p.name.split("_")[1] for p in logdir.glob("group_*")} == set(groups.values())

    local_files, cluster_files = generated_run[2], output_hashes(tmp_path / "slurm")  # the local run: conftest
    assert any(f.startswith("work/generated/") for f in local_files)
    assert "results/figures/generation_comparison.png" in local_files
    assert cluster_files == local_files
