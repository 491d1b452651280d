"""Shared test set-up: headless plots, a hypothesis profile that tolerates CasADi's first-call cost, and the
session's Dask cluster of the campaign tests (``dask_client``)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "mrctrl", deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "mrctrl"))


def _children():
    """Child processes of this one, multiprocessing's resource tracker aside (it lives until exit)."""
    import psutil

    return [c for c in psutil.Process().children(recursive=True)
            if "resource_tracker" not in " ".join(c.cmdline())]


def _listening_ports():
    import psutil

    procs = [psutil.Process(), *psutil.Process().children(recursive=True)]
    return sorted({c.laddr.port for p in procs for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN})


@pytest.fixture(scope="session")
def dask_client():
    """One Dask LocalCluster of 2 worker processes for the session (the campaign tests share it); on teardown
    no child process and no listening port may be left."""
    import psutil

    from controllers.campaign import local_client

    before = {c.pid for c in _children()}
    with local_client(2) as client:
        yield client
    left = [c for c in _children() if c.pid not in before]
    psutil.wait_procs(left, timeout=10)
    left = [" ".join(c.cmdline())[:100] for c in _children() if c.pid not in before]
    assert left == [], f"child processes left by the Dask cluster: {left}"
    assert _listening_ports() == [], f"listening ports left: {_listening_ports()}"


@pytest.fixture(scope="session")
def paper_dir(tmp_path_factory, worker_id):
    """`mrctrl paper --out DIR` run once for the session: the end-to-end test of the paper and the checks of
    its sections' files share it (each run takes a minute or more). Under pytest-xdist the workers share one
    run: the first builds it under a lock in the session's common temporary folder, the others wait and read it."""
    import fcntl

    from mrctrl.cli import main

    if worker_id == "master":
        out = tmp_path_factory.mktemp("paper") / "paper"
        assert main(["paper", "--out", str(out), "--quiet"]) == 0
        return out
    root = tmp_path_factory.getbasetemp().parent  # common to the session's workers
    out, done = root / "paper" / "paper", root / "paper.done"
    with open(root / "paper.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            out.parent.mkdir(exist_ok=True)
            assert main(["paper", "--out", str(out), "--quiet"]) == 0
            done.write_text("ok")
    return out
