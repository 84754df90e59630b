"""
Identify the FOPDT model of many bags at once: worker processes or a Dask cluster.

Each bag is read, aligned and fitted exactly as ``sysid fit BAG`` does (:func:`fit_one`),
in a worker process of this machine (``concurrent.futures.ProcessPoolExecutor``) or, given
a scheduler address, on a ``dask.distributed`` cluster. A bag that fails gives a row with
its error; the others go on. The rows keep the order of the bags given.
"""
from __future__ import annotations

import concurrent.futures
import csv
from dataclasses import dataclass, field
import math
import multiprocessing
import os
from pathlib import Path
from typing import Iterable, Sequence

from sysid.errors import ConfigError, SysidError

__all__ = ['BatchJob', 'BatchRow', 'bags_in', 'fit_many', 'fit_one', 'format_summary',
           'write_table']

_BAG_SUFFIXES = ('.mcap', '.db3')
_FILE_SUFFIXES = ('.lvm', '.tdms', '.csv', '.mat')
_COLUMNS = ('bag', 'samples', 'T', 'T_lo', 'T_hi', 'K', 'K_lo', 'K_hi', 'tau', 'tau_lo',
            'tau_hi', 'dc_gain', 'nrmse_validation', 'warnings', 'error')


@dataclass(frozen=True)
class BatchJob:
    """
    One bag to fit, with the options of ``sysid fit``.

    Attributes
    ----------
    bag : str
        Bag folder, ``.mcap``/``.db3`` file or data file.
    input, output : str
        ``TOPIC[:NAME]`` specs of input and measured output.
    method : str
        'oe' or 'euler-ls'.
    tau, max_delay, dt : float or None
        Known delay [s], longest delay searched [s], sample period [s].
    validation_fraction : float
        Share of the record held out.

    """

    bag: str
    input: str = 'plant/input'
    output: str = 'plant/measurement'
    method: str = 'oe'
    tau: float | None = None
    max_delay: float | None = None
    validation_fraction: float = 1.0 / 3.0
    dt: float | None = None


@dataclass(frozen=True)
class BatchRow:
    """
    The result of one bag: the estimates with 95 % intervals, or the error.

    Attributes
    ----------
    bag : str
        The bag as given.
    samples : int
        Samples fitted and validated (0 on error).
    T, K, tau, dc_gain : float
        Estimates (NaN on error): time constant [s], input gain, delay [s], K*T.
    ci : dict of str to (lo, hi)
        95 % intervals of 'T', 'K', 'tau'.
    nrmse_validation : float
        Validation fit [%] (NaN without validation part or on error).
    warnings : tuple of str
        Problems of the data and notes of the fit.
    error : str or None
        Why the bag could not be fitted.

    """

    bag: str
    samples: int = 0
    T: float = math.nan
    K: float = math.nan
    tau: float = math.nan
    dc_gain: float = math.nan
    ci: dict[str, tuple[float, float]] = field(default_factory=dict)
    nrmse_validation: float = math.nan
    warnings: tuple[str, ...] = ()
    error: str | None = None


def fit_one(job: BatchJob) -> BatchRow:
    """
    Read, align and fit one bag as ``sysid fit`` does; errors become the row's error.

    Parameters
    ----------
    job : BatchJob
        The bag and the fit options.

    Returns
    -------
    BatchRow
        Estimates and warnings, or the error (a SysidError's message; anything else is
        named with its type, so that one broken file does not stop a fleet).

    """
    # Imported here so that a worker (or a Dask task) only loads what a fit needs.
    from sysid.bag.signals import parse_topic_spec, read_signal
    from sysid.ident.data import align_io
    from sysid.ident.fopdt.fit import fit_fopdt
    try:
        u_topic, u_names = parse_topic_spec(job.input)
        y_topic, y_names = parse_topic_spec(job.output)
        data = align_io(read_signal(job.bag, u_topic, u_names),
                        read_signal(job.bag, y_topic, y_names), job.dt)
        fit = fit_fopdt(data, method=job.method, max_delay=job.max_delay, tau=job.tau,
                        validation_fraction=job.validation_fraction)
    except SysidError as err:
        return BatchRow(job.bag, error=str(err))
    except Exception as err:  # noqa: BLE001 - one unreadable bag must not stop the batch
        return BatchRow(job.bag, error=f'{type(err).__name__}: {err}')
    return BatchRow(job.bag, samples=fit.data.N, T=fit.T, K=fit.K, tau=fit.tau,
                    dc_gain=fit.dc_gain, ci={k: fit.ci[k] for k in ('T', 'K', 'tau')},
                    nrmse_validation=math.nan if fit.nrmse_validation is None
                    else fit.nrmse_validation,
                    warnings=tuple(dict.fromkeys([*fit.data.problems, *fit.notes])))


def fit_many(jobs: Sequence[BatchJob], *, workers: int | None = None,
             scheduler: str | None = None) -> list[BatchRow]:
    """
    Fit many bags in parallel; one row per job, in the jobs' order.

    Parameters
    ----------
    jobs : sequence of BatchJob
        The bags.
    workers : int, optional
        Worker processes on this machine (default: its CPU count); 1 runs in this process.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (e.g. ``tcp://host:8786``): the fits
        run on its workers instead, which must have sysid installed and see the bags at
        the same paths.

    Returns
    -------
    list of BatchRow
        The results.

    Raises
    ------
    ConfigError
        workers is not positive, or the scheduler cannot be reached.

    """
    if scheduler is not None:
        return _fit_on_dask(jobs, scheduler)
    count = (os.cpu_count() or 1) if workers is None else workers
    if count < 1:
        raise ConfigError(f'--jobs must be a positive number of processes; got {count}')
    if count == 1 or len(jobs) <= 1:
        return [fit_one(job) for job in jobs]
    _load_fit_modules()
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(count, len(jobs)),
                                                mp_context=_worker_context(),
                                                initializer=_start_worker) as pool:
        return list(pool.map(fit_one, jobs))


def _load_fit_modules() -> None:
    """Import what :func:`fit_one` uses, so that forked workers start with it loaded."""
    # About 1 s of imports (numpy, scipy, rosbags, the fit) per worker otherwise: as much
    # as the fits of a few small bags.
    import sysid.bag.signals  # noqa: F401
    import sysid.ident.data  # noqa: F401
    import sysid.ident.fopdt.fit  # noqa: F401


def _worker_context() -> multiprocessing.context.BaseContext:
    """Fork where there is fork (the workers inherit the loaded modules), else the default."""
    if 'fork' in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context('fork')
    return multiprocessing.get_context()


def _start_worker() -> None:
    """Give each worker process one BLAS thread: the pool already has a process per core."""
    # Two workers with two OpenBLAS threads each on two cores spin against each other.
    from threadpoolctl import threadpool_limits
    threadpool_limits(limits=1)


def _fit_on_dask(jobs: Sequence[BatchJob], scheduler: str) -> list[BatchRow]:
    try:
        from distributed import Client
    except ImportError as err:
        raise ConfigError('--scheduler needs dask.distributed: pip install '
                          'distributed (pinned in requirements.txt)') from err
    try:
        client = Client(scheduler, timeout=10)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as err:
        raise ConfigError(f'cannot reach the Dask scheduler at {scheduler} ({err}); start '
                          'one with `dask scheduler` or check the address') from err
    try:
        futures = client.map(fit_one, list(jobs), pure=False)
        return list(client.gather(futures))  # type: ignore[no-untyped-call]
    finally:
        client.close()  # type: ignore[no-untyped-call]


def bags_in(paths: Iterable[str]) -> list[str]:
    """
    Expand folders of bags: a path that is itself a bag stays, a folder gives its bags.

    A folder is a folder of bags when it has no ``metadata.yaml`` and holds at least one
    bag folder (one with ``metadata.yaml`` or ``.mcap``/``.db3`` files); it contributes
    the bag folders and the ``.mcap``/``.db3``/data files directly inside it, sorted by
    name. Anything else is one bag (a folder of MCAP files alone too: the files of a
    recorder killed before it wrote ``metadata.yaml``).

    Parameters
    ----------
    paths : iterable of str
        Bags and folders of bags, as given on the command line.

    Returns
    -------
    list of str
        The bags, in the order given (folders expanded in place).

    """
    out: list[str] = []
    for given in paths:
        path = Path(given)
        if not path.is_dir() or (path / 'metadata.yaml').exists() or not any(
                child.is_dir() and _is_bag_folder(child) for child in path.iterdir()):
            out.append(given)  # a bag (a folder of MCAP files alone is one, unindexed)
            continue
        out += [str(child) for child in sorted(path.iterdir())
                if (child.is_dir() and _is_bag_folder(child)) or
                (child.is_file() and child.suffix in _BAG_SUFFIXES + _FILE_SUFFIXES)]
    return out


def _is_bag_folder(path: Path) -> bool:
    return (path / 'metadata.yaml').exists() or any(
        child.suffix in _BAG_SUFFIXES for child in path.iterdir() if child.is_file())


def _num(value: float, fmt: str = '.6g') -> str:
    return '' if math.isnan(value) else format(value, fmt)


def write_table(rows: Sequence[BatchRow], path: str | Path) -> Path:
    """
    Write the rows as CSV: bag, samples, T, K, tau with 95 % bounds, K*T, fit, warnings.

    Parameters
    ----------
    rows : sequence of BatchRow
        The results.
    path : str or pathlib.Path
        The CSV file to write (replaced if it exists).

    Returns
    -------
    pathlib.Path
        The file.

    """
    target = Path(path)
    with target.open('w', newline='') as file:
        writer = csv.writer(file)
        writer.writerow(_COLUMNS)
        for row in rows:
            bounds = [_num(v) for key in ('T', 'K', 'tau')
                      for v in (getattr(row, key), *row.ci.get(key, (math.nan, math.nan)))]
            writer.writerow([row.bag, row.samples, *bounds, _num(row.dc_gain),
                             _num(row.nrmse_validation, '.2f'), '; '.join(row.warnings),
                             row.error or ''])
    return target


def format_summary(rows: Sequence[BatchRow]) -> str:
    """
    Format the rows as a text table, one line per bag, with the count of failed bags.

    Parameters
    ----------
    rows : sequence of BatchRow
        The results.

    Returns
    -------
    str
        Lines without a trailing newline.

    """
    width = max([len('bag'), *(len(r.bag) for r in rows)])
    lines = [f'{"bag":<{width}}  {"T [s]":>22}  {"K":>22}  {"tau [s]":>22}  {"fit %":>6}  '
             'warnings']
    for row in rows:
        if row.error is not None:
            lines.append(f'{row.bag:<{width}}  error: {row.error}')
            continue
        cells = [f'{_num(getattr(row, k), ".4g")} [{_num(row.ci[k][0], ".4g")}, '
                 f'{_num(row.ci[k][1], ".4g")}]' for k in ('T', 'K', 'tau')]
        lines.append(f'{row.bag:<{width}}  {cells[0]:>22}  {cells[1]:>22}  {cells[2]:>22}  '
                     f'{_num(row.nrmse_validation, ".1f"):>6}  {len(row.warnings)}')
    failed = sum(r.error is not None for r in rows)
    lines.append(f'{len(rows) - failed} of {len(rows)} bags fitted, {failed} failed')
    return '\n'.join(lines)
