"""Driving a calibration: score the trials whose cases have ended, rebuild the optimiser from the stored
trials, propose new trials until ``parallel`` are in flight and ``trials`` have been proposed.

``advance(study_id)`` is idempotent and is called wherever a calibration can move on: by the API when
the study is submitted, by a worker when one of its cases ends, and by every worker's sweeper. Nothing
but the stored trials is needed to rebuild the optimiser, so a calibration goes on after any restart
(simulations/CALIBRATION.md).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import redis
from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from core import fleet
from simulations import calibration as calib
from simulations import get_kind
from simulations.study import StudySpec
from storage import results
from storage import trials as trial_store
from storage.db import session_scope
from storage.models import FINISHED, Case, Study, Trial
from storage.provenance import expected_yade_version

from . import dispatch

log = logging.getLogger("grainlab.calibration")

MAX_ROUNDS = 50  # proposals finished at once by a cache hit are scored and followed by more, up to this often
DEFAULT_PARALLEL = 2  # trials in flight when the spec leaves it out and no worker reports its slots


def advance(study_id: int) -> list[int]:
    """Move a calibration on; returns the ids of the cases it queued."""
    queued: list[int] = []
    for _ in range(MAX_ROUNDS):
        try:
            new, again = _advance_once(study_id)
        except IntegrityError:  # another process stored the same trial number first: it moves the study on
            log.info("calibration %s: another process proposed the next trial", study_id)
            return queued
        if new:
            dispatch.dispatch_or_defer(set(new))
            queued += new
        if not again:
            return queued
    return queued


def advance_running() -> None:
    """Every running calibration, once (the sweeper's share: a calibration whose worker stopped between
    the end of a case and its next proposal goes on)."""
    with session_scope() as session:
        ids = list(session.scalars(select(Study.id).where(Study.calibration_state == "running")))
    for study_id in ids:
        try:
            advance(study_id)
        except Exception:  # noqa: BLE001 - one calibration's trouble must not hold up the others
            log.exception("calibration %s could not move on", study_id)


def _advance_once(study_id: int) -> tuple[list[int], bool]:
    """One round: (ids of the cases queued, whether a proposal finished at once and wants another round)."""
    with session_scope() as session:
        # one process at a time proposes for a study (PostgreSQL; SQLite serialises writers anyway)
        study = session.scalar(select(Study).where(Study.id == study_id).with_for_update())
        if study is None or study.calibration_state is None:
            return [], False
        spec = StudySpec.model_validate(study.spec)
        cal = spec.calibrate
        trials = trial_store.list_trials(session=session, study_id=study_id)
        cases = trial_store.trial_cases(session=session, study_id=study_id)
        for trial in trials:
            _score(session, cal, trial, cases.get(trial.number, []))
        if study.calibration_state != "running":
            return [], False
        running = sum(t.state == "running" for t in trials)
        if len(trials) >= cal.trials or study.cancel_requested:
            if not running:
                _conclude(study, cal, trials)
            return [], False
        parallel = cal.parallel or _fleet_slots()
        kind = get_kind(study.kind)
        yade_version = expected_yade_version()
        new: list[int] = []
        again = False
        while running < parallel and len(trials) < cal.trials:
            number = len(trials)
            values = propose(cal, kind, trials, number)
            raws = calib.trial_cases(cal, spec.base, values)
            try:
                models = [kind.validate(raw) for raw in raws]
            except ValidationError as exc:  # values the bounds allow but the base refuses: a failed trial
                trials.append(trial_store.refused_trial(session=session, study=study, number=number, values=values,
                                                        reason=f"its cases are not valid: {_first_error(exc)}"))
                continue
            points = [{"trial": number, **values,
                       **({calib.PRESSURE: raw[calib.PRESSURE]} if len(raws) > 1 else {})} for raw in raws]
            trial, added = trial_store.add_trial(session=session, study=study, number=number, values=values,
                                                 cases=models, points=points, yade_version=yade_version)
            trials.append(trial)
            if all(c.state == "done" for c in added):  # every case a cache hit: scored in the next round
                again = True
                break
            running += 1
            new += [c.id for c in added if c.state == "queued"]
        if new or again:
            log.info("calibration %s: %d trial(s) proposed, %d running", study_id, len(trials), running)
        session.flush()
        return new, again


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    return f"{'.'.join(str(p) for p in err['loc']) or 'case'}: {err['msg']}"[:500]


def _score(session, cal: calib.Calibrate, trial: Trial, cases: list[Case]) -> None:
    """A trial's state from its cases; its misfit once they are all done."""
    states = [c.state for c in cases]
    if trial.state == "cancelled" and not all(s == "done" for s in states):
        return  # cancelled with its study: stays so unless its cases were retried to the end
    if not cases and trial.state == "failed":
        return  # refused before it had cases (trial_store.refused_trial)
    if not cases or any(s not in FINISHED for s in states):
        trial_store.score(session=session, trial=trial, state="running")
    elif "failed" in states or "cancelled" in states:
        bad = next(c for c in cases if c.state != "done")
        state = "failed" if bad.state == "failed" else "cancelled"
        trial_store.score(session=session, trial=trial, state=state,
                          reason=f"case {bad.id} {bad.state}: {bad.reason or 'no reason given'}")
    elif trial.state != "done":
        try:
            runs = [(_curves(c), dict(c.summary or {})) for c in cases]
            value, parts = calib.misfit(cal, runs)
        except (OSError, KeyError, ValueError) as exc:
            trial_store.score(session=session, trial=trial, state="failed", reason=f"could not be scored: {exc}")
            return
        trial_store.score(session=session, trial=trial, state="done", misfit=round(value, 8), parts=parts)


def _curves(case: Case) -> dict[str, Any]:
    ds = results.open_dataset(case.result_path)
    return {name: ds[name].values for name in (calib.AXIS, *calib.CURVES) if name in ds}


def _conclude(study: Study, cal: calib.Calibrate, trials: list[Trial]) -> None:
    """Every trial proposed has ended: the calibration is done, or failed when no trial scored."""
    if study.cancel_requested:
        study.calibration_state = "cancelled"
        return
    done = [t for t in trials if t.state == "done"]
    info = dict(study.calibration_info or {})
    if done:
        study.calibration_state = "done"
        info["importance"] = importance(cal, get_kind(study.kind), trials)
    else:
        reasons = sorted({t.reason or "no reason given" for t in trials})
        study.calibration_state = "failed"
        info["reason"] = f"every trial failed ({len(trials)}): " + "; ".join(reasons)[:2000]
    study.calibration_info = info


def _fleet_slots() -> int:
    """Trials in flight when the spec leaves ``parallel`` out: the live workers' case slots."""
    try:
        return fleet.fleet_slots() or DEFAULT_PARALLEL
    except redis.RedisError:
        return DEFAULT_PARALLEL


# ---------- the optimiser ----------

def _distributions(cal: calib.Calibrate, kind) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution, IntDistribution

    out = {}
    for name, b in cal.free.items():
        if kind.params_model.model_fields[name].annotation is int:
            out[name] = IntDistribution(int(b.low), int(b.high), log=b.log)
        else:
            out[name] = FloatDistribution(b.low, b.high, log=b.log)
    return out


def startup_trials(cal: calib.Calibrate) -> int:
    """Random trials before TPE models the results: Optuna's 10, fewer for a small budget (at least two
    per free parameter)."""
    return max(2 * len(cal.free), min(10, cal.trials // 4))


def _sampler(cal: calib.Calibrate, number: int):
    import optuna

    seed = (cal.seed + number) % 2**32  # a fixed proposal for a given history: a rebuilt optimiser repeats it
    if cal.method == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    # multivariate: φ and β_r act together on the peak; constant_liar: trials in flight are not proposed again
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                      n_startup_trials=startup_trials(cal))


def rebuild(cal: calib.Calibrate, kind, trials: list[Trial], number: int):
    """An Optuna study holding the stored trials: done ones with their misfit, running ones as running."""
    import optuna
    from optuna.trial import TrialState, create_trial

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dists = _distributions(cal, kind)
    study = optuna.create_study(direction="minimize", sampler=_sampler(cal, number))
    for t in trials:
        params = {name: t.params[name] for name in dists}
        if t.state == "done" and t.misfit is not None and math.isfinite(t.misfit):
            study.add_trial(create_trial(params=params, distributions=dists, value=t.misfit))
        else:
            state = TrialState.RUNNING if t.state == "running" else TrialState.FAIL
            study.add_trial(create_trial(params=params, distributions=dists, state=state))
    return study, dists


def propose(cal: calib.Calibrate, kind, trials: list[Trial], number: int) -> dict[str, Any]:
    """The next trial's free values (ask), rounded to calib.SIGNIFICANT digits within their bounds."""
    study, dists = rebuild(cal, kind, trials, number)
    asked = study.ask(dists)
    return {name: calib.rounded(asked.params[name], cal.free[name],
                                integer=kind.params_model.model_fields[name].annotation is int) for name in dists}


def importance(cal: calib.Calibrate, kind, trials: list[Trial]) -> dict[str, float] | None:
    """Optuna's parameter importance (PED-ANOVA) over the scored trials; None with
    fewer than two of them or a single free parameter."""
    import optuna

    done = [t for t in trials if t.state == "done"]
    if len(done) < 2 or len(cal.free) < 2:
        return None
    study, _ = rebuild(cal, kind, done, len(trials))
    try:
        # PED-ANOVA: deterministic, and needs no scikit-learn (fANOVA does)
        evaluator = optuna.importance.PedAnovaImportanceEvaluator()
        return {k: round(float(v), 4) for k, v in optuna.importance.get_param_importances(
            study, evaluator=evaluator).items()}
    except (ValueError, RuntimeError) as exc:  # e.g. every trial the same misfit
        log.info("no parameter importance: %s", exc)
        return None

