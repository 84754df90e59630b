"""sysid fit on many bags: the batch equals the single fits and survives a corrupt bag."""
from __future__ import annotations

import concurrent.futures
import csv
from pathlib import Path
import shutil

import pytest

from sysid import align_io, fit_fopdt, read_signal
from sysid.cli import main
from sysid.ident.batch import _start_worker, _worker_context, bags_in, BatchJob, fit_many, fit_one

BAG = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'


@pytest.fixture
def fleet(tmp_path: Path) -> Path:
    """Two copies of the sample bag, a bag cut short, a bag without storage, a junk file."""
    root = tmp_path / 'fleet'
    root.mkdir()
    for name in ('a', 'b'):
        shutil.copytree(BAG, root / name)
    cut = root / 'c_truncated.mcap'
    cut.write_bytes(next(BAG.glob('*.mcap')).read_bytes()[:3000])
    (root / 'd_empty').mkdir()
    shutil.copy(BAG / 'metadata.yaml', root / 'd_empty' / 'metadata.yaml')
    (root / 'e_junk.mcap').write_bytes(b'not an mcap file at all')
    (root / 'notes.txt').write_text('not a bag, skipped')
    return root


def single(bag: Path) -> object:
    u = read_signal(bag, 'plant/input')
    y = read_signal(bag, 'plant/measurement')
    return fit_fopdt(align_io(u, y))


def test_batch_rows_equal_single_fits_and_errors_are_rows(fleet: Path) -> None:
    bags = bags_in([str(fleet)])
    assert [Path(b).name for b in bags] == ['a', 'b', 'c_truncated.mcap', 'd_empty',
                                            'e_junk.mcap']
    rows = fit_many([BatchJob(b) for b in bags], workers=2)
    ref = single(BAG)
    for row in rows[:2]:
        # The same function in another process: the same numbers, bit for bit.
        assert row.error is None
        assert (row.T, row.K, row.tau) == (ref.T, ref.K, ref.tau)  # type: ignore[attr-defined]
        assert row.ci['T'] == ref.ci['T']  # type: ignore[attr-defined]
    assert all(row.error for row in rows[2:])
    assert 'not an MCAP file' in str(rows[4].error)
    assert repr(rows[:2]) == repr([fit_one(BatchJob(bags[0])), fit_one(BatchJob(bags[1]))])


def blas_threads() -> list[int]:
    """Threads of each BLAS library loaded in this process."""
    import numpy  # noqa: F401  (loads OpenBLAS if a worker has not yet)
    from threadpoolctl import threadpool_info
    return [lib['num_threads'] for lib in threadpool_info() if lib['user_api'] == 'blas']


def test_workers_run_one_blas_thread_each() -> None:
    # Two workers with a BLAS thread per core each oversubscribe the cores. (On a one-core
    # machine BLAS has one thread anyway and this cannot fail.)
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=_worker_context(),
                                                initializer=_start_worker) as pool:
        threads = pool.submit(blas_threads).result()
    assert threads and all(n == 1 for n in threads)


def test_cli_fits_a_folder_and_writes_one_table(fleet: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    table = tmp_path / 'fits.csv'
    code = main(['fit', str(fleet), '--jobs', '2', '--table', str(table)])
    out = capsys.readouterr().out
    assert code == 1  # some bags failed; the others are in the table
    assert '2 of 5 bags fitted, 3 failed' in out
    rows = list(csv.DictReader(table.open()))
    assert [Path(r['bag']).name for r in rows][:2] == ['a', 'b']
    assert float(rows[0]['T']) == pytest.approx(single(BAG).T, rel=1e-5)  # type: ignore
    assert rows[2]['error'] and not rows[0]['error']


def test_cli_refuses_out_with_many_bags(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(BAG), str(BAG), '--out', 'x.yaml']) == 1
    assert '--out and --plot write one model' in capsys.readouterr().err


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_rows(fleet: Path) -> None:
    distributed = pytest.importorskip('distributed')
    bags = bags_in([str(fleet)])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host='127.0.0.1') as cluster:
        rows = fit_many([BatchJob(b) for b in bags], scheduler=cluster.scheduler_address)
    # repr: the failed rows hold NaN, which == does not match; float repr is exact.
    assert repr(rows) == repr(fit_many([BatchJob(b) for b in bags], workers=1))
