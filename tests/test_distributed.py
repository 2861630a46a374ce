"""Sharded sweeps: two host devices, and two processes joined by `jax.distributed`.

Each case runs in subprocesses (the device count and the distributed runtime are
fixed when JAX starts) while this process computes the same sweep on one
device; every element's metrics must agree to 1e-12 (relative). The sweep is
small (6 elements, 200 Euler steps of the paper model) and chunks of 3 are
padded to 4 on two devices, so the padding to a multiple of the device count is
exercised too.
"""

from __future__ import annotations

import copy
import json
import os
import socket
import subprocess
import sys

import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import Simulation, simulate_batch
from rrr3jax.sweeps import SweepOptions, sweep
from rrr3jax.sweeps.batches import grid

GRID = {"gains.kp": [20.0, 50.0, 100.0], "gains.kd[1]": [0.5, 2.0]}
CHUNK = 3
TIMEOUT = 300  # [s] per subprocess; a hung coordinator fails the test instead of CI

SCRIPT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
config_file, out, pid, port = sys.argv[1:5]
if port != "-":
    jax.distributed.initialize(
        coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=int(pid),
        initialization_timeout=120,
    )
import numpy as np
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import Simulation
from rrr3jax.sweeps.batches import grid
from rrr3jax.sweeps import SweepOptions, sweep
spec = json.load(open(config_file))
sim = Simulation.from_config(config_from_dict(spec["config"]))
result = sweep(sim, grid(spec["grid"]), SweepOptions(chunk_size=spec["chunk"]))
extra = {}
if port == "-":  # simulate_batch over a mesh of every device: 3 robots padded to 4
    from rrr3jax.simulation import batch_mesh, simulate_batch
    kp = np.asarray(sim.gains.kp) * np.array([[1.0], [2.0], [3.0]])
    trajectory = simulate_batch(sim, {"gains.kp": kp}, mesh=batch_mesh(), chunk_size=1)
    extra["batch_theta"] = np.asarray(trajectory.theta)
np.savez(out, devices=result.num_devices, processes=jax.process_count(),
         local=len(jax.local_devices()), **result.metrics, **extra)
if port != "-":
    jax.distributed.shutdown()
"""


def config_data() -> dict:
    data = copy.deepcopy(helpers.canonical_data())
    data["environment"] = {"gravity": [0.0, 0.0]}
    data["model"] = {"kind": "paper"}
    data["controller"] = {"kind": "pd", "kp": 50.0, "kd": 1.0, "target_pose": [0.76, 0.44, 0.01]}
    data["simulation"] = {"duration": 0.4, "dt": 0.002, "integrator": "euler"}
    return data


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(tmp, name, pid="0", port="-", devices=1):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    if devices > 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    out = tmp / f"{name}.npz"
    command = [sys.executable, "-c", SCRIPT, str(tmp / "spec.json"), str(out), pid, port]
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    return process, out


def wait(process) -> str:
    try:
        output, _ = process.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
        pytest.fail(f"subprocess timed out after {TIMEOUT} s:\n{output[-3000:]}")
    assert process.returncode == 0, output[-3000:]
    return output


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Starts the subprocesses, computes the one-device sweep meanwhile, collects all."""
    tmp = tmp_path_factory.mktemp("distributed")
    spec = dict(config=config_data(), grid=GRID, chunk=CHUNK)
    (tmp / "spec.json").write_text(json.dumps(spec))
    port = str(free_port())
    started = {
        "two_devices": launch(tmp, "two_devices", devices=2),
        "process_0": launch(tmp, "process_0", "0", port),
        "process_1": launch(tmp, "process_1", "1", port),
    }
    sim = Simulation.from_config(config_from_dict(config_data()), jnp.float64)
    local = sweep(sim, grid(GRID), SweepOptions(chunk_size=CHUNK, devices=jax.devices()[:1]))
    results = {}
    for name, (process, out) in started.items():
        wait(process)
        with np.load(out) as data:
            results[name] = {k: data[k] for k in data.files}
    return local, results


def assert_same_metrics(local, remote):
    for name, values in local.metrics.items():
        # Elements are independent: only the batch layout differs, so 1e-12 relative.
        np.testing.assert_allclose(remote[name], values, rtol=1e-12, atol=0, err_msg=name)


def test_two_host_devices_match_one_device(runs):
    local, results = runs
    assert local.num_devices == 1 and local.computed.all()
    two = results["two_devices"]
    assert int(two["devices"]) == 2 and int(two["local"]) == 2
    assert_same_metrics(local, two)
    assert (two["status"] == 0).all() and np.isfinite(two["iae"]).all()


def test_simulate_batch_over_two_host_devices_matches_one(runs):
    """`simulate_batch(mesh=batch_mesh())` on 2 devices (3 robots padded to 4, chunks of
    1 per device) against the same batch on this process's one device (1e-12)."""
    _, results = runs
    sim = Simulation.from_config(config_from_dict(config_data()), jnp.float64)
    kp = np.asarray(sim.gains.kp) * np.array([[1.0], [2.0], [3.0]])  # (3 robots, 3 joints)
    local = simulate_batch(sim, {"gains.kp": kp})
    remote = results["two_devices"]["batch_theta"]
    assert remote.shape == local.theta.shape and not np.allclose(remote[0], remote[2])
    np.testing.assert_allclose(remote, local.theta, rtol=0, atol=1e-12)


def test_two_processes_share_the_batch_and_gather_the_metrics(runs):
    local, results = runs
    for name in ("process_0", "process_1"):
        result = results[name]
        assert int(result["processes"]) == 2 and int(result["local"]) == 1
        assert int(result["devices"]) == 2  # the mesh spans both processes
        assert_same_metrics(local, result)  # each process holds every element's metrics
