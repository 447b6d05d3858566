"""Monte Carlo campaigns: many closed-loop runs of one mission, on Dask.

A campaign varies mission settings across N runs (``--vary``):

- ``KEY`` where KEY names a seed (e.g. ``following.disturbances.seed``): run k uses the
  mission's seed + k;
- ``KEY=A:B``: values evenly spaced from A to B over the runs (e.g.
  ``network.loss_probability=0:0.5``);
- ``KEY=V1,V2,...``: the listed values, cycled over the runs;
- ``initial_gamma_spread=A:B`` (a pseudo-key): gamma_i(0) drawn uniformly from [0, s] with
  s spaced from A to B, from a generator seeded by (mission seed, k).

Each run draws its own seeds for what is random in the mission, so ``--runs N`` alone is a
Monte Carlo campaign: the seed of random disturbances (``following.disturbances.seed``, when a
disturbance is of kind ``random``) and of link drops (``network.seed``, for a ``lossy``
network) of run k are the first words of ``numpy.random.SeedSequence([seed, k])`` with the
mission's master ``seed``. They are columns of the table, so any run can be flown again alone.
A ``--vary`` of one of these seeds sets it instead, and ``fixed_seeds=True``
(``--fixed-seeds``) keeps the mission's own seeds in every run (a parameter study without
noise between runs).

Every run is a pure function of (mission, k), so the table does not depend on how many
workers ran it or in which order: a serial run and a Dask cluster give identical rows.
The paths are planned once when no varied key changes what the planner sees.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, SupportsInt, TypedDict, cast

import numpy as np

from fleetsync.mission.errors import BadInput, NotCertified
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.spec import Mission

if TYPE_CHECKING:
    from fleetsync.geometry.trajectory import Trajectory
    from fleetsync.mission.certfile import CertifyOutcome
    from fleetsync.mission.pipeline import PlanOutcome
    from fleetsync.mission.safety import TrackingBound

__all__ = [
    "RunPayload",
    "SweepResult",
    "SweepSummary",
    "Variation",
    "campaign_tracking_bound",
    "failed_runs",
    "fly_campaign",
    "mission_trajectories",
    "parse_variation",
    "run_seeds",
    "run_sweep",
    "sweep_payloads",
    "verdict_columns",
]

#: top-level sections of the mission that the planner never reads
_SIM_ONLY = ("coordination", "network", "following", "simulation", "seed")
GAMMA_SPREAD = "initial_gamma_spread"
DISTURBANCE_SEED = "following.disturbances.seed"
NETWORK_SEED = "network.seed"

#: the metrics of one run that go into the table, in column order
COLUMNS = (
    "coordinated",
    "coordination_time_s",
    "min_separation_m",
    "min_separation_time_s",
    "separation_ok",
    "arrival_spread_s",
    "max_x_tc_norm",
    "final_x_tc_norm",
    "peak_gamma_spread_s",
    "gamma_dot_min",
    "gamma_dot_max",
    "speed_limit_ok",
    "accel_limit_ok",
    "all_finite",
)


#: a cell of runs.csv: a varied value or a metric of the run
Cell = float | int | bool | str | None
#: one run's row of runs.csv
Row = dict[str, Cell]


class RunPayload(TypedDict):
    """What a worker needs to fly run k: its mission document and the values it varied."""

    run: int
    doc: dict[str, object]
    varied: dict[str, float | int]


class Quantiles(TypedDict):
    """min, median and max over the runs (None when no run has the value)."""

    min: float | None
    median: float | None
    max: float | None


#: CPU seconds of flights above which a campaign's flights go to a local Dask cluster
DASK_WORTH_S = 20.0

#: confidence 1 - beta of the campaign's scenario bound on rho (:mod:`fleetsync.verify.scenario`)
SUMMARY_CONFIDENCE = 0.95


class SweepSummary(TypedDict):
    """summary.json of a campaign.

    ``fraction_verdict_ok`` is the share of runs whose whole flight verdict passes and
    ``failed_runs`` names the others with their failing checks. ``rho_m`` is the largest
    fleet position error over the runs; as a scenario bound it is exceeded by a further run
    of the same distribution with probability at most ``rho_epsilon`` at confidence
    ``rho_confidence`` (``rho_statement``), which holds only when the runs are independent
    draws of one distribution (no ``--vary`` of a setting).
    """

    runs: int
    clearance_m: float
    fraction_kept_clearance: float
    fraction_coordinated: float
    fraction_verdict_ok: float
    failed_runs: list[str]
    min_separation_m: Quantiles
    coordination_time_s: Quantiles
    rho_m: float
    rho_epsilon: float
    rho_confidence: float
    rho_statement: str


@dataclass(frozen=True)
class Variation:
    """One ``--vary`` option: a mission key and the value it takes in run k."""

    key: str
    kind: str  # "seed" | "range" | "list"
    values: tuple[float, ...] = ()

    def value(self, base: object, k: int, runs: int) -> float | int:
        """The value of run k of ``runs`` (``base``: the mission's own, for a seed)."""
        if self.kind == "seed":
            return int(cast("SupportsInt | str", base or 0)) + k
        if self.kind == "range":
            lo, hi = self.values
            return lo if runs == 1 else lo + (hi - lo) * k / (runs - 1)
        return self.values[k % len(self.values)]


def parse_variation(text: str) -> Variation:
    """Parse one ``--vary`` option (module docstring)."""
    key, sep, spec = text.partition("=")
    key = key.strip()
    if not key:
        raise BadInput(f"--vary {text!r}: no key")
    if not sep:
        if key.split(".")[-1] != "seed" and not key.endswith("_seed"):
            raise BadInput(f"--vary {key}: give values (KEY=A:B or KEY=V1,V2), or vary a seed")
        return Variation(key, "seed")
    try:
        if ":" in spec:
            lo, hi = (float(s) for s in spec.split(":"))
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError
            return Variation(key, "range", (lo, hi))
        values = tuple(float(s) for s in spec.split(","))
        if not values or not all(math.isfinite(v) for v in values):
            raise ValueError
        return Variation(key, "list", values)
    except ValueError:
        raise BadInput(f"--vary {text!r}: expected KEY=A:B or KEY=V1,V2,... with numbers") from None


def _get(doc: dict[str, object], path: list[str]) -> object:
    node: object = doc
    for part in path:
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _set(doc: dict[str, object], path: list[str], value: object, key: str) -> None:
    node: object = doc
    for part in path[:-1]:
        if not isinstance(node, dict):
            raise BadInput(f"--vary {key}: '{part}' is not a section of the mission")
        node = node.setdefault(part, {})
    if not isinstance(node, dict):
        raise BadInput(f"--vary {key}: cannot set '{path[-1]}' there")
    node[path[-1]] = value


def _integral(value: float | int, base: object) -> float | int:
    if isinstance(base, int) and not isinstance(base, bool) and float(value).is_integer():
        return int(value)
    return value


def random_seed_keys(m: Mission) -> tuple[str, ...]:
    """The seed keys of the parts of ``m`` that are random (module docstring)."""
    keys = []
    dist = m.following.disturbances
    if m.following.type == "se3" and "random" in (dist.thrust.kind, dist.moment.kind):
        keys.append(DISTURBANCE_SEED)
    if m.network.random:
        keys.append(NETWORK_SEED)
    return tuple(keys)


def run_seeds(m: Mission, k: int) -> dict[str, int]:
    """The seeds run k draws from the master seed: ``SeedSequence([m.seed, k])``'s first words."""
    keys = random_seed_keys(m)
    words = np.random.SeedSequence([int(m.seed), k]).generate_state(len(keys), dtype=np.uint32)
    return {key: int(w) for key, w in zip(keys, words, strict=True)}


def run_document(
    m: Mission,
    variations: Sequence[Variation],
    k: int,
    runs: int,
    *,
    fixed_seeds: bool = False,
) -> dict[str, object]:
    """The mission document of run k, and the values it varied (under '__varied__')."""
    doc: dict[str, object] = m.model_dump(mode="json")
    varied: dict[str, float | int] = {}
    explicit = {v.key for v in variations}
    if not fixed_seeds:
        for key, seed in run_seeds(m, k).items():
            if key not in explicit:
                _set(doc, key.split("."), seed, key)
                varied[key] = seed
    for var in variations:
        if var.key == GAMMA_SPREAD:
            spread = var.value(None, k, runs)
            rng = np.random.default_rng([int(m.seed), k])
            gammas = rng.uniform(0.0, spread, size=len(m.vehicles))
            initial = {name: float(g) for name, g in zip(m.names, gammas, strict=True)}
            _set(doc, ["coordination", "initial_gamma"], initial, GAMMA_SPREAD)
            varied[GAMMA_SPREAD] = spread
            continue
        path = var.key.split(".")
        base = _get(doc, path)
        value = _integral(var.value(base, k, runs), base)
        _set(doc, path, value, var.key)
        varied[var.key] = value
    doc["__varied__"] = varied
    return doc


def _plans_once(variations: Sequence[Variation]) -> bool:
    return all(v.key == GAMMA_SPREAD or v.key.split(".")[0] in _SIM_ONLY for v in variations)


def sweep_payloads(
    m: Mission, variations: Sequence[Variation], runs: int, *, fixed_seeds: bool = False
) -> list[RunPayload]:
    """The documents of all runs, each validated (a bad --vary value is reported once)."""
    docs: list[RunPayload] = []
    for k in range(runs):
        doc = run_document(m, variations, k, runs, fixed_seeds=fixed_seeds)
        varied = cast(dict[str, float | int], doc.pop("__varied__"))
        try:
            mission_from_dict(doc, f"run {k} of the sweep")
        except BadInput as exc:
            raise BadInput(f"--vary gives an invalid mission: {exc}") from None
        docs.append({"run": k, "doc": doc, "varied": varied})
    return docs


def simulate_run(payload: RunPayload, trajectories: Sequence[Trajectory] | None = None) -> Row:
    """One run of a campaign: plan if needed, simulate, return its row (a pure function)."""
    from fleetsync.mission.safety import measured_tracking_bound
    from fleetsync.mission.simulate import simulate_mission

    m = mission_from_dict(payload["doc"], f"run {payload['run']}")
    if trajectories is None:
        trajectories = mission_trajectories(m)
    flight = simulate_mission(m, trajectories)
    metrics = flight.metrics
    row: Row = {"run": payload["run"], **payload["varied"]}
    for key in COLUMNS:
        row[key] = cast(Cell, metrics.get(key))  # COLUMNS: scalar metrics
    row["rho_m"] = measured_tracking_bound(flight.log.e_x_norm)
    row |= verdict_columns(cast("Mapping[str, object]", metrics["flight_verdict"]))
    return row


def verdict_columns(verdict: Mapping[str, object]) -> Row:
    """The flight verdict of one run as columns: ``verdict_ok``, and per check its ``_ok``,
    its worst value and when (``_worst``, ``_t_s``), in the verdict's order."""
    row: Row = {"verdict_ok": bool(verdict["ok"])}
    for check in cast(list[dict[str, Cell]], verdict["checks"]):
        key = str(check["key"])
        row[f"{key}_ok"] = check["ok"]
        row[f"{key}_worst"] = check["worst"]
        row[f"{key}_t_s"] = check["t_s"]
    return row


def failed_runs(rows: Sequence[Row]) -> list[str]:
    """Each run whose flight verdict fails, with the checks it fails: ``run 3 (separation)``."""
    out = []
    for r in rows:
        if r.get("verdict_ok") is False:
            checks = [k[: -len("_ok")] for k, v in r.items() if k.endswith("_ok") and v is False
                      and k != "verdict_ok" and f"{k[:-3]}_worst" in r]  # fmt: skip
            out.append(f"run {r['run']} ({', '.join(checks)})")
    return out


def fly_campaign(
    m: Mission,
    trajectories: Sequence[Trajectory],
    runs: int,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> list[Row]:
    """``runs`` independent flights of ``m`` along given paths, each with its own seeds.

    Run k draws the seeds of what is random in ``m`` from ``SeedSequence([m.seed, k])``
    (:func:`run_seeds`). The first flight is flown here (it compiles or loads the loop);
    with more than one CPU the others go to a local Dask cluster when they would take
    longer here than :data:`DASK_WORTH_S` (starting the workers, each loading the compiled
    loop, costs seconds of CPU), and otherwise to threads of this process
    (:func:`_run_on_threads`). Every run is a pure function of (mission, k), so where it ran
    does not change the rows.

    Returns
    -------
    list of dict
        One row per run, in run order, with ``rho_m`` (the flight's largest fleet position
        error, m) and the flight verdict's columns (:func:`verdict_columns`).
    """
    import time

    from fleetsync.mission.figureproc import usable_cpus

    payloads = sweep_payloads(m, [], runs)
    start = time.process_time()
    rows = [simulate_run(payloads[0], trajectories)]
    took = time.process_time() - start
    if progress:
        progress(1, runs)
    rest = payloads[1:]
    cpus = usable_cpus()

    def shifted(done: int, total: int) -> None:
        if progress:
            progress(done + 1, runs)

    if rest and cpus > 1 and took * len(rest) > DASK_WORTH_S:
        rows += _run_on_dask(rest, trajectories, None, cpus, shifted)
    elif rest and cpus > 1:
        rows += _run_on_threads(rest, trajectories, cpus, shifted)
    else:
        for p in rest:
            rows.append(simulate_run(p, trajectories))
            if progress:
                progress(len(rows), runs)
    return sorted(rows, key=lambda r: cast(int, r["run"]))


def _run_on_threads(
    payloads: list[RunPayload],
    trajectories: Sequence[Trajectory],
    workers: int,
    progress: Callable[[int, int], None],
) -> list[Row]:
    """Runs on a pool of threads in this process: the compiled loop releases the GIL.

    No worker starts or loads the loop, which is what makes Dask's processes worth it only
    for long campaigns; the Python around each flight (its setup and metrics, about a
    quarter of its CPU on swap8-certified) still takes turns.
    """
    from concurrent.futures import ThreadPoolExecutor, as_completed

    rows: list[Row] = []
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(simulate_run, p, trajectories) for p in payloads]
        try:
            for future in as_completed(futures):
                rows.append(future.result())
                progress(len(rows), len(payloads))
        except BaseException:
            # Ctrl-C or a failed run: the flights not yet started are not flown
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return rows


@dataclass(frozen=True)
class SweepResult:
    """The rows of a campaign (one dict per run, in run order) and its summary."""

    rows: list[Row]
    summary: SweepSummary


def summarise(rows: Sequence[Row], clearance_m: float) -> SweepSummary:
    """Fractions and quantiles over the runs."""
    sep = np.array([r["min_separation_m"] for r in rows if r["min_separation_m"] is not None])
    ct = np.array([r["coordination_time_s"] for r in rows if r["coordination_time_s"] is not None])
    n = len(rows)

    def q(a: np.ndarray) -> Quantiles:
        if a.size == 0:
            return {"min": None, "median": None, "max": None}
        return {"min": float(a.min()), "median": float(np.median(a)), "max": float(a.max())}

    from fleetsync.verify.scenario import scenario_bound

    rho = scenario_bound([cast(float, r["rho_m"]) for r in rows], SUMMARY_CONFIDENCE)
    return {
        "runs": n,
        "clearance_m": clearance_m,
        "fraction_kept_clearance": sum(bool(r["separation_ok"]) for r in rows) / n,
        "fraction_coordinated": sum(bool(r["coordinated"]) for r in rows) / n,
        "fraction_verdict_ok": sum(bool(r["verdict_ok"]) for r in rows) / n,
        "failed_runs": failed_runs(rows),
        "min_separation_m": q(sep),
        "coordination_time_s": q(ct),
        "rho_m": rho.value,
        "rho_epsilon": rho.epsilon,
        "rho_confidence": rho.confidence,
        "rho_statement": rho.describe(),
    }


def run_sweep(
    m: Mission,
    variations: Sequence[Variation],
    runs: int,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    fixed_seeds: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run a campaign on Dask (a local cluster of processes by default) or serially.

    Parameters
    ----------
    m : Mission
        The campaign's mission; run k flies ``run_document(m, variations, k, runs)``.
    variations : sequence of Variation
        The ``--vary`` options, applied in order.
    runs : int
        Number of runs, >= 1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    serial : bool
        Run in this process, without Dask (the reference the tests compare against).
    fixed_seeds : bool
        Every run keeps the mission's own random seeds instead of drawing its own.
    progress : callable(done, total), optional
        Called after each finished run.
    """
    if runs < 1:
        raise BadInput(f"--runs must be >= 1, got {runs}")
    payloads = sweep_payloads(m, variations, runs, fixed_seeds=fixed_seeds)
    trajectories = None
    if _plans_once(variations):
        trajectories = mission_trajectories(m)
    rows: list[Row] = []
    if serial:
        for p in payloads:
            rows.append(simulate_run(p, trajectories))
            if progress:
                progress(len(rows), runs)
    else:
        rows = _run_on_dask(payloads, trajectories, scheduler, workers, progress)
    rows.sort(key=lambda r: cast(int, r["run"]))
    return SweepResult(rows, summarise(rows, m.clearance))


def _run_on_dask(
    payloads: list[RunPayload],
    trajectories: Sequence[Trajectory] | None,
    scheduler: str | None,
    workers: int | None,
    progress: Callable[[int, int], None] | None,
) -> list[Row]:
    import logging
    import os

    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise BadInput(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        else:
            cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                # the nanny's "still alive after 4 s, killing" at shutdown is not the user's
                # business; errors still show
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        with client:
            shared = client.scatter(trajectories, broadcast=True) if trajectories else None
            futures = client.map(simulate_run, payloads, trajectories=shared, pure=False)
            rows = []
            for future in as_completed(futures):
                rows.append(future.result())
                if progress:
                    progress(len(rows), len(payloads))
            return rows
    finally:
        if cluster is not None:
            cluster.close()


def campaign_tracking_bound(
    m: Mission,
    trajectories: Sequence[Trajectory],
    progress: Callable[[int, int], None] | None = None,
) -> TrackingBound:
    """rho of ``m`` flown along ``trajectories``, with what it rests on (safety module docstring).

    As many independent flights (:func:`fly_campaign`) as ``following.tracking_scenario``
    asks for give a scenario bound; a model with nothing random is one flight, every flight
    of it.
    """
    from fleetsync.mission.safety import TrackingBound
    from fleetsync.verify.scenario import scenario_bound, scenario_size

    wanted = m.following.tracking_scenario
    random = bool(random_seed_keys(m))
    flights = scenario_size(wanted.epsilon, wanted.confidence) if random else 1
    rows = fly_campaign(m, trajectories, flights, progress=progress)
    draws = [float(cast(float, r["rho_m"])) for r in rows]
    if not random:
        return TrackingBound(draws[0], "deterministic")
    bound = scenario_bound(draws, wanted.confidence)
    return TrackingBound(bound.value, "scenario", bound)


#: flights of the safety chain's probe, and the factor its largest error is inflated by
PROBE_FLIGHTS = 8
PROBE_INFLATION = 1.5


def probe_tracking_bound(m: Mission, trajectories: Sequence[Trajectory]) -> TrackingBound:
    """A quick estimate of rho that places the safety chain's first margin (never a bound).

    The largest fleet position error of :data:`PROBE_FLIGHTS` independent flights (the
    first flights of the campaign :func:`campaign_tracking_bound` flies), times
    :data:`PROBE_INFLATION`: the largest of 59 or 299 flights exceeds the largest of 8, and
    a margin planned a little wide closes the chain in one campaign where one planned short
    needs another. Its source is "measured": a measurement, never a guarantee.
    """
    from fleetsync.mission.safety import TrackingBound

    rows = fly_campaign(m, trajectories, PROBE_FLIGHTS)
    worst = max(float(cast(float, r["rho_m"])) for r in rows)
    return TrackingBound(PROBE_INFLATION * worst, "measured")


def mission_trajectories(m: Mission) -> list[Trajectory]:
    """The paths the vehicles fly: given, or the plan ``fleetsync run`` flies (certified).

    That is the plan at E plus a numeric ``planner.clearance_margin``, or with ``auto`` the
    plan out of the safety chain (:func:`fleetsync.mission.safety.close_chain`: planned at E
    plus the separation timing and following take, rho as ``run`` finds it: declared, or
    bounded by :func:`campaign_tracking_bound`), so that a campaign or a script flies what
    ``run`` certified, not a plan at E.
    """
    from fleetsync.mission.certify import certify_plan_outcome
    from fleetsync.mission.pipeline import given_trajectories, plan_mission
    from fleetsync.mission.safety import (
        close_chain,
        declared_tracking_bound,
        margin_named,
        planning_mission,
    )

    if m.paths:
        return given_trajectories(m)
    setting = m.planner.clearance_margin
    if setting != "auto":
        try:
            return list(plan_mission(planning_mission(m, float(setting))).plan.trajectories)
        except NotCertified as exc:
            raise margin_named(exc, m, float(setting)) from None
    declared = declared_tracking_bound(m, None)
    found: list[TrackingBound] = [] if declared is None else [declared]

    def measure(mission: Mission, outcome: PlanOutcome) -> TrackingBound:
        found[:] = [campaign_tracking_bound(mission, list(outcome.plan.trajectories))]
        return found[0]

    def certify(mission: Mission, outcome: PlanOutcome, rho: float | None) -> CertifyOutcome:
        return certify_plan_outcome(mission, outcome, rho, found[0].source if found else None)

    def probe(mission: Mission, outcome: PlanOutcome) -> TrackingBound:
        return probe_tracking_bound(mission, list(outcome.plan.trajectories))

    chain = close_chain(m, rho_option=None, plan=plan_mission, certify=certify, measure=measure,
                        probe=probe if random_seed_keys(m) else None)  # fmt: skip
    return list(chain.plan.plan.trajectories)
