"""The study of ``tricopter tune``: Optuna trials of a :class:`~tricopter.tune.problem.Problem`, kept
in SQLite (``DIR/study.db``) so that a study stopped in any way resumes where it was.

* The sampler is CMA-ES (``cmaes``) or TPE, seeded; the design's own gains are the first trial, so
  the report always has the baseline.
* One process at a time (``DIR/.lock``, an ``flock``); a trial left RUNNING belongs to a process
  that died: it is marked failed and its parameters are asked again first, every finished trial
  is kept. A study of another problem in ``DIR`` (another sweep, kind, design or tunables) is
  refused unless ``restart``.
* Locally a trial's batch uses every core; with a Dask scheduler one trial runs per worker
  (``ask`` ahead, ``tell`` as they finish), each on one core.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import Interrupted, OutputError, ValidationIssue
from .problem import Problem, Score, evaluate

__all__ = ["STUDY_FILE", "StudyOutcome", "problem_fingerprint", "run_study"]

STUDY_FILE = "study.db"
_STUDY_NAME = "tricopter-tune"

Evaluate = Callable[[Problem, dict[str, float]], Score]


@dataclass(frozen=True)
class StudyOutcome:
    """What a study holds when it is done.

    Attributes
    ----------
    trials : list of dict
        Every finished trial: ``number``, ``objective``, ``params``, ``success_rate``,
        ``quantile``, ``refused``, ``wall_s``.
    best : dict
        The best of them.
    start : dict
        The first (the design's own gains).
    wall_s : float
        Wall time of this session's trials.
    """

    trials: list[dict[str, Any]]
    best: dict[str, Any]
    start: dict[str, Any]
    wall_s: float


def problem_fingerprint(problem: Problem) -> str:
    """A hash of what decides a trial's objective: the sweep (its fingerprint), the kind, design,
    tunables and the objective's settings (not the number of trials or held-out runs)."""
    settings = dataclasses.asdict(problem.settings)
    for key in ("trials", "held_out_runs"):
        settings.pop(key)
    content = {
        "sweep": problem.spec.fingerprint(),
        "kind": problem.kind,
        "design": problem.design,
        "tunables": [dataclasses.asdict(t) for t in problem.tunables],
        "base": problem.base,
        "settings": settings,
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _distributions(problem: Problem):
    import optuna

    return {t.name: optuna.distributions.FloatDistribution(t.low, t.high, log=t.log) for t in problem.tunables}


def _sampler(problem: Problem):
    import optuna

    s = problem.settings
    if s.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=s.seed)
    return optuna.samplers.CmaEsSampler(seed=s.seed, warn_independent_sampling=False)


def _open(problem: Problem, out: Path, restart: bool, notify: Callable[[str], None]):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{(out / STUDY_FILE).resolve()}")
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    fingerprint = problem_fingerprint(problem)
    if _STUDY_NAME in names:
        study = optuna.load_study(study_name=_STUDY_NAME, storage=storage, sampler=_sampler(problem))
        held = study.user_attrs.get("fingerprint")
        if held != fingerprint and not restart:
            raise OutputError(
                ValidationIssue(
                    "--out",
                    f"{out / STUDY_FILE} holds a study of another problem ({study.user_attrs.get('problem', '?')}); "
                    "tune into another directory, or pass --restart to discard it",
                )
            )
        if restart:
            optuna.delete_study(study_name=_STUDY_NAME, storage=storage)
            notify(f"--restart: the study in {out / STUDY_FILE} was discarded")
            names = []
    if _STUDY_NAME not in names:
        study = optuna.create_study(
            study_name=_STUDY_NAME, storage=storage, direction="minimize", sampler=_sampler(problem)
        )
        study.set_user_attr("fingerprint", fingerprint)
        study.set_user_attr("problem", f"{problem.kind} ({problem.design}) on {problem.spec.source}")
        study.enqueue_trial(problem.start())
    return study, storage


def _recover(study, storage, notify: Callable[[str], None]) -> None:
    """Trials left RUNNING by a process that died: failed, and asked again first."""
    import optuna

    stale = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    for t in stale:
        storage.set_trial_state_values(t._trial_id, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(dict(t.params) if t.params else None, skip_if_exists=False)
    if stale:
        notify(f"{len(stale)} trial(s) were cut short by a stop; they fly again first")


def _record(trial: Any) -> dict[str, Any]:
    score = trial.user_attrs.get("score", {})
    return {
        "number": trial.number,
        "objective": trial.value,
        "params": dict(trial.params),
        "success_rate": score.get("success_rate"),
        "quantile": score.get("quantile"),
        "refused": score.get("refused", ""),
        "wall_s": score.get("wall_s"),
    }


def _tell(study, trial, score: Score, wall_s: float) -> None:
    trial.set_user_attr(  # one attribute: one write to the database
        "score",
        {"success_rate": score.success_rate, "quantile": score.quantile, "refused": score.refused, "wall_s": wall_s},
    )
    study.tell(trial, score.objective)


def _finished(study) -> list:
    import optuna

    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def run_study(
    problem: Problem,
    out: Path,
    *,
    evaluate_fn: Evaluate | None = None,
    workers: int = 1,
    client: Any = None,
    restart: bool = False,
    notify: Callable[[str], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> StudyOutcome:
    """Run (or resume) the study until ``problem.settings.trials`` trials are finished.

    Parameters
    ----------
    problem : Problem
    out : Path
        The study's directory (created).
    evaluate_fn : callable, optional
        ``evaluate_fn(problem, params) -> Score`` (default: :func:`~tricopter.tune.problem.evaluate`
        on ``workers`` cores); the tests pass a stub with a known minimum.
    workers : int
        Cores for a local trial's batch.
    client : distributed.Client, optional
        Run trials on its workers, one per worker at a time.
    restart : bool
        Discard a study already in ``out``.
    notify : callable, optional
        Progress and notes: trial n of N, best so far, time left.
    stop : callable, optional
        Polled between trials; True ends the study early (an interrupt).

    Raises
    ------
    Interrupted
        On Ctrl-C or SIGTERM (every finished trial is kept; the one cut short flies again first
        when the same command is run again).
    OutputError
        ``out`` holds a study of another problem (without ``restart``), or another process uses it.
    """
    from ..sweep.store import sweep_lock

    say = notify or (lambda text: None)
    out.mkdir(parents=True, exist_ok=True)
    with sweep_lock(out, say, what="tuning study"):
        study, storage = _open(problem, out, restart, say)
        _recover(study, storage, say)
        t0 = time.perf_counter()
        if client is None:
            run = evaluate_fn or (lambda p, params: evaluate(p, params, workers=workers)[0])
            _run_local(study, problem, run, say, stop, t0)
        else:
            _run_dask(study, problem, client, evaluate_fn, say, stop, t0)
        wall = time.perf_counter() - t0
        trials = [_record(t) for t in _finished(study)]
    best = min(trials, key=lambda r: r["objective"])
    return StudyOutcome(trials, best, trials[0], wall)


class _Progress:
    """Trial n of N, the best so far and the time left, from counts kept here (the database is
    read once, at the start)."""

    def __init__(self, study, problem: Problem, say, t0: float):
        finished = _finished(study)
        self.n = len(finished)
        best = min(finished, key=lambda t: t.value) if finished else None
        self.best = (best.value, best.number) if best is not None else (math.inf, -1)
        self.total, self.say, self.t0, self.here = problem.settings.trials, say, t0, 0

    def done(self, number: int, score: Score) -> None:
        self.n += 1
        self.here += 1
        if score.objective < self.best[0]:
            self.best = (score.objective, number)
        left = max(self.total - self.n, 0) * (time.perf_counter() - self.t0) / self.here
        refused = f" (refused: {score.refused[:80]})" if score.refused else ""
        self.say(
            f"trial {self.n} of {self.total}: J = {score.objective:.4g}, success {100 * score.success_rate:.0f} %"
            f"{refused}; best J = {self.best[0]:.4g} (trial {self.best[1]}); about {_duration(left)} left"
        )


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _run_local(study, problem: Problem, run: Evaluate, say, stop, t0: float) -> None:
    distributions = _distributions(problem)
    progress = _Progress(study, problem, say, t0)
    while progress.n < problem.settings.trials:
        if stop is not None and stop():
            raise _interrupted(study, problem)
        trial = study.ask(distributions)
        t1 = time.perf_counter()
        try:
            score = run(problem, dict(trial.params))
        except KeyboardInterrupt:
            _cut_short(study, trial)
            raise _interrupted(study, problem) from None
        _tell(study, trial, score, time.perf_counter() - t1)
        progress.done(trial.number, score)


def _remote_trial(problem: Problem, params: dict[str, float], evaluate_fn) -> tuple[str, Score, float]:
    """A trial on a Dask worker (one core), with the worker's source hash."""
    from .._cache import CODE_HASH

    t1 = time.perf_counter()
    score = evaluate_fn(problem, params) if evaluate_fn is not None else evaluate(problem, params, workers=1)[0]
    return CODE_HASH, score, time.perf_counter() - t1


def _run_dask(study, problem: Problem, client, evaluate_fn, say, stop, t0: float) -> None:
    from distributed import as_completed

    from .._cache import CODE_HASH
    from ..errors import TricopterError

    distributions = _distributions(problem)
    slots = max(1, sum(client.nthreads().values()))
    pending = {}
    progress = _Progress(study, problem, say, t0)
    asked = progress.n
    futures = as_completed()

    def submit() -> None:
        nonlocal asked
        trial = study.ask(distributions)
        future = client.submit(_remote_trial, problem, dict(trial.params), evaluate_fn, pure=False)
        pending[future.key] = trial
        futures.add(future)
        asked += 1

    try:
        while asked < problem.settings.trials and len(pending) < slots:
            submit()
        for future in futures:
            trial = pending.pop(future.key)
            code_hash, score, wall = future.result()
            if code_hash != CODE_HASH:
                raise TricopterError(
                    f"a Dask worker runs other tricopter code (source hash {code_hash}, here {CODE_HASH}); "
                    "install the same version on every worker"
                )
            _tell(study, trial, score, wall)
            progress.done(trial.number, score)
            if stop is not None and stop():
                raise KeyboardInterrupt
            if asked < problem.settings.trials:
                submit()
    except KeyboardInterrupt:
        for trial in pending.values():
            _cut_short(study, trial)
        raise _interrupted(study, problem) from None


def _cut_short(study, trial) -> None:
    """A trial stopped before its score: failed, and asked again first next time."""
    import optuna

    study.tell(trial, state=optuna.trial.TrialState.FAIL)
    study.enqueue_trial(dict(trial.params))


def _interrupted(study, problem: Problem) -> Interrupted:
    n = len(_finished(study))
    return Interrupted(
        f"interrupted: {n} of {problem.settings.trials} trials kept in the study; run the same command to resume"
    )
