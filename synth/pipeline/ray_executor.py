"""``synth run --executor ray``: each stage a Ray task, on a local Ray instance or a cluster.

A task runs :func:`synth.pipeline.scheduler.run_node`, exactly what a local worker runs, with
the stage's ``num_cpus`` reserved. Requirements of a cluster (``--address ray://HOST:10001`` or
``--address auto`` on a node of it):

- the runs root is one path every node sees, a shared filesystem mounted at the same place
  (NFS, Lustre, ...): tasks read their inputs from it and write their runs into it; the
  store's locks are ``flock`` locks, which the shared filesystem must honour;
- every node has the same synth checkout or wheel and the same stage plugins
  (``SYNTH_STAGE_MODULES``) installed, and sees the pipeline file and any ``zoo/`` file at
  the same path. A task computes its node's key from its own code; the scheduler refuses a
  run whose key differs from the driver's, so a node with other code cannot slip a run in.

A worker process lost mid-stage (killed, out of memory, its node gone) makes Ray retry the
task (``max_retries``); the retry finds the lost run's lock released and its checkpoint in
the work folder, and resumes from it.
"""

from __future__ import annotations

import importlib.util
import logging
import os
from pathlib import Path

from synth.errors import ConfigError

log = logging.getLogger(__name__)

#: Times Ray reruns a task whose worker process died (not a stage that raised).
MAX_RETRIES = 3


def _ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray: pip install 'synth[ray]' (ray 2.60)") from None
    return ray


def _module_dirs(modules: tuple[str, ...]) -> list[str]:
    """sys.path entries a fresh process needs to import the stage modules (plugins outside synth)."""
    dirs = []
    for module in modules:
        spec = importlib.util.find_spec(module.split(".")[0])
        if spec is None or not spec.origin:
            continue
        top = Path(spec.origin).parent
        dirs.append(str(top.parent if spec.submodule_search_locations else top))
    return list(dict.fromkeys(dirs))


def _task(job):
    from synth.pipeline.scheduler import run_node

    return run_node(job)


class RayExecutor:
    """Stages as Ray tasks. Starts a local Ray instance when none is running and no address is given.

    Args:
        pipe: The pipeline (its stage modules are made importable by a local instance's workers).
        address: A Ray cluster's address; None starts (or joins an initialised) local instance.
        num_cpus: CPUs of a local instance (default: all).
        max_retries: Retries of a task whose worker process died.
    """

    def __init__(self, pipe=None, address: str | None = None, num_cpus: int | None = None,
                 max_retries: int = MAX_RETRIES):
        if address is not None:
            _check_reachable(address)  # before importing Ray, which alone takes seconds
        ray = self.ray = _ray()
        self._started = False
        if not ray.is_initialized():
            if address is None:
                modules = tuple(dict.fromkeys(n.spec.module for n in pipe.nodes.values())) if pipe else ()
                old = os.environ.get("PYTHONPATH")
                path = [*_module_dirs(modules), *(old or "").split(os.pathsep)]
                os.environ["PYTHONPATH"] = os.pathsep.join(p for p in dict.fromkeys(path) if p)
                try:  # the local instance's workers inherit this environment
                    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                             configure_logging=False, runtime_env=_numerics_env())
                finally:
                    if old is None:
                        os.environ.pop("PYTHONPATH", None)
                    else:
                        os.environ["PYTHONPATH"] = old
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False, runtime_env=_numerics_env())
            self._started = True
        self._remote = ray.remote(max_retries=max_retries)(_task)
        self._pending: set = set()
        self._cpus = 0  # the cluster's CPUs when last asked (slots)

    def slots(self) -> int:
        """The cluster's CPUs (asked again each time: a cluster may grow or shrink)."""
        self._cpus = max(int(self.ray.cluster_resources().get("CPU", 1)), 1)
        return self._cpus

    def cost(self, num_cpus: int) -> int:
        """The CPUs a node's task reserves: its ``num_cpus``, never more than the cluster has."""
        return min(num_cpus, self._cpus or self.slots())

    def submit(self, job, num_cpus: int):
        from dataclasses import replace

        job = replace(job, root=str(Path(job.root).resolve()), pipeline=_absolute(job.pipeline))
        ref = self._remote.options(num_cpus=self.cost(num_cpus)).remote(job)  # never more than there is
        self._pending.add(ref)
        return ref

    def wait(self, handles: list, timeout: float) -> list:
        ready, _ = self.ray.wait(handles, num_returns=1, timeout=timeout)
        return ready

    def result(self, handle):
        self._pending.discard(handle)
        try:
            return self.ray.get(handle)
        except self.ray.exceptions.RayTaskError as exc:
            raise exc.as_instanceof_cause() from None

    def shutdown(self, cancel: bool) -> None:
        if cancel:
            for ref in self._pending:
                try:
                    self.ray.cancel(ref, force=True)
                except Exception as exc:  # a task whose owner or worker is already gone: nothing to cancel
                    log.warning("could not cancel a Ray task (%s): %s", type(exc).__name__, exc)
        self._pending.clear()
        if self._started:
            self.ray.shutdown()


#: Seconds to wait for a Ray client address to accept a connection before saying it does not.
CONNECT_TIMEOUT_S = 5.0


def _check_reachable(address: str) -> None:
    """Fail in one line, within seconds, when a ``ray://HOST:PORT`` address has nothing listening
    (``ray.init`` retries for about 40 s and ends in a long traceback)."""
    import socket

    if not address.startswith("ray://"):
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not port.isdigit():
        raise ConfigError(f"--address {address}: expected ray://HOST:PORT (the Ray client port, usually 10001)")
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ConfigError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); start one "
                          "(`ray start --head`) or leave --address out for a local instance") from None


def _numerics_env() -> dict:
    """A runtime env that starts every Ray worker under this process's numerics profile (a worker
    process outlives its tasks, so the variables must be there before it loads numpy and torch)."""
    from synth import numerics

    profile = numerics.get_profile()
    env = {var: value for var, value in profile.environment().items() if value is not None}
    return {"env_vars": {**env, numerics.PROFILE_VAR: profile.name}}


def _absolute(pipeline: str) -> str:
    path = Path(pipeline)
    return str(path.resolve()) if path.exists() else pipeline


__all__ = ["MAX_RETRIES", "RayExecutor"]
