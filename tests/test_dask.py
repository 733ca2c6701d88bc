"""granudisp batch --scheduler: the rows partitioned over a real dask.distributed cluster (a
scheduler and two worker processes on the loopback, started here) give the local run's file."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

distributed = pytest.importorskip("distributed")

from granudisp import sweeps  # noqa: E402
from granudisp.cli import main  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=40)
    yield cluster
    cluster.close()


def test_cluster_run_is_the_local_run(cluster, scenarios_dir, tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    n = 1200
    h = rng.uniform(0.3, 2.0, n)
    h[[10, 700]] = -1.0  # row errors travel back from the workers
    pq.write_table(pa.table({"scenario": [f"r{i}" for i in range(n)], "flow.h [m]": h,
                             "material.d [cm]": rng.uniform(0.5, 5.0, n)}), tmp_path / "rows.parquet")
    base = str(scenarios_dir / "landslide.toml")
    local = tmp_path / "local.parquet"
    assert CliRunner().invoke(main, ["batch", base, str(tmp_path / "rows.parquet"), "-o", str(local)]).exit_code == 1
    monkeypatch.setattr(sweeps, "CHUNK_ROWS", 250)  # five partitions over the two workers
    remote = tmp_path / "remote.parquet"
    address = cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    result = CliRunner().invoke(main, ["batch", base, str(tmp_path / "rows.parquet"), "-o", str(remote),
                                       "--scheduler", address])
    assert result.exit_code == 1 and "2 of 1200 rows failed" in result.output, result.output
    ours, theirs = pq.read_table(remote), pq.read_table(local)
    assert ours.equals(theirs)  # same digits, same order, the same error texts
    assert ours.column("error").to_pylist()[700].startswith("flow.h:")
    assert set(cluster.scheduler_info.get("workers", {})) and len(cluster.workers) == 2


def test_unreachable_scheduler_is_one_error_line(scenarios_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(sweeps, "CONNECT_TIMEOUT", "1s")  # nothing listens on port 9 (discard)
    pq.write_table(pa.table({"flow.h [m]": [1.0]}), tmp_path / "rows.parquet")
    result = CliRunner().invoke(main, ["batch", str(scenarios_dir / "landslide.toml"), str(tmp_path / "rows.parquet"),
                                       "-o", str(tmp_path / "out.parquet"), "--scheduler", "tcp://127.0.0.1:9"])
    assert result.exit_code == 2 and "cannot reach tcp://127.0.0.1:9" in result.output
