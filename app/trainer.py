"""The trainer: a process that runs queued learning sessions one at a time, in order.

A session continues the active model under synaptic intelligence on what the graph holds and that model
lacks — its upload, and any backlog (`what_to_learn`) — with some of its upload's task instances'
parameters held back for evaluation, and unlearns replaced parameters. It stores the result as a new model
version and activates it only if it does not forget (REM on a held-back sample of earlier parameter triples
≥ the configured threshold), is not significantly worse than its parent on its own held-out triples (`gate`),
and its parent is still the active version. A database that is full or locked for a while neither fails a
session nor loses its training: heartbeats are best effort, and the trained model waits in memory until the
database takes it (`run_session`)."""

from __future__ import annotations

import logging
import math
import random
import signal
import threading
import time
from dataclasses import replace

from sqlalchemy.exc import OperationalError

from app.config import Settings
from app.db.engine import Database, database_unusable
from app.kg import views
from app.kg.schema import GraphSchema
from app.kge.graph import Triple
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.predict import Predictor
from app.kg import repository as repo
from app.kge.state import ModelState, continue_session, train_initial
from app.kge.train import Progress
from app.models import registry
from app.sessions import service as sessions

log = logging.getLogger("irmkg.trainer")
PARAMETERS = views.PARAMETER_RELATIONS
# The held-out gate refuses a child only when its losses against the parent are unlikely to be chance: an exact
# one-sided sign test over the answers exactly one of the two got right (McNemar), at this level.
GATE_SIGNIFICANCE = 0.05


def answers(state: ModelState, tasks: list[str], description: list[Triple]) -> dict[tuple[str, str], str]:
    """Top answers of a model for parameter queries, folding in whatever it does not know."""
    known = set(state.graph.entity_id)
    predictor = Predictor(state.graph, state.model, state.triples)
    unknown = [x for x in description if x[0] not in known or x[2] not in known]
    folded = predictor.fold_in(unknown) if unknown else None
    out = {}
    for task in tasks:
        res = (folded or predictor).predict(task, PARAMETERS)
        for r in PARAMETERS:
            out[(task, r)] = res[r].names[0] if res[r].names else ""
    return out


def evaluate_session(parent: ModelState, child: ModelState, heldout: list[Triple], description: list[Triple],
                     remember_sample: list[Triple]) -> dict:
    """Metrics that gate activation: accuracy on the session's held-out triples (child vs parent) and
    REM: of the earlier parameter triples the parent got right, the share the child still gets right."""
    metrics: dict = {"heldout_triples": len(heldout), "remember_sample": len(remember_sample)}
    if heldout:
        tasks = sorted({h for h, _, _ in heldout})
        want = {(h, r): t for h, r, t in heldout}
        got_child = answers(child, tasks, description)
        got_parent = answers(parent, tasks, description)
        metrics["heldout_accuracy"] = sum(got_child[k] == v for k, v in want.items()) / len(want)
        metrics["heldout_accuracy_parent"] = sum(got_parent[k] == v for k, v in want.items()) / len(want)
        # the discordant answers: only the parent right (the child's losses), only the child right (its wins)
        metrics["heldout_losses"] = sum(got_parent[k] == v != got_child[k] for k, v in want.items())
        metrics["heldout_wins"] = sum(got_child[k] == v != got_parent[k] for k, v in want.items())
    if remember_sample:
        tasks = sorted({h for h, _, _ in remember_sample})
        want = {(h, r): t for h, r, t in remember_sample}
        before = answers(parent, tasks, [])
        after = answers(child, tasks, [])
        right_before = [k for k, v in want.items() if before[k] == v]
        metrics["rem"] = sum(after[k] == want[k] for k in right_before) / len(right_before) if right_before else 1.0
        metrics["earlier_accuracy_before"] = len(right_before) / len(want)
        metrics["earlier_accuracy_after"] = sum(after[k] == v for k, v in want.items()) / len(want)
    return metrics


def sign_test_p(losses: int, wins: int) -> float:
    """One-sided exact sign test: the chance of at least `losses` losses among `losses + wins` discordant
    answers if the child were as good as the parent (each discordant answer a fair coin)."""
    n = losses + wins
    return sum(math.comb(n, k) for k in range(losses, n + 1)) / 2 ** n if n else 1.0


def gate(metrics: dict, min_rem: float) -> list[str]:
    """Why a session's model must not be activated (empty: it may): it forgets earlier triples (REM below
    `min_rem`), or it answers its own held-out triples worse than its parent beyond chance. A few-triple
    held-out set cannot show that: one lost answer of three is p = 0.5, so only the REM gate speaks there."""
    reasons = []
    if metrics.get("rem", 1.0) < min_rem:
        reasons.append(f"forgets: REM {metrics['rem']:.3f} < {min_rem}")
    losses, wins = metrics.get("heldout_losses", 0), metrics.get("heldout_wins", 0)
    if losses > wins and (p := sign_test_p(losses, wins)) < GATE_SIGNIFICANCE:
        reasons.append(f"held-out accuracy {metrics['heldout_accuracy']:.3f} below the parent's "
                       f"{metrics['heldout_accuracy_parent']:.3f}: {losses} answers lost, {wins} won "
                       f"(sign test p = {p:.3f} < {GATE_SIGNIFICANCE})")
    return reasons


def split_heldout(session_id: int, triples: list[Triple], share: float) -> tuple[list[Triple], list[Triple]]:
    """(training triples, held-out parameter triples): a seeded share of the session's task instances keep
    only their description for training; their parameters are kept back to test the new model."""
    tasks = sorted({h for h, r, _ in triples if r in PARAMETERS})
    k = int(len(tasks) * share) if len(tasks) >= 5 else 0
    held = set(random.Random(session_id).sample(tasks, k))
    return [x for x in triples if not (x[0] in held and x[1] in PARAMETERS)], [x for x in triples if x[0] in held and x[1] in PARAMETERS]


def what_to_learn(parent: ModelState, graph: list[Triple], uploaded: list[Triple]) -> tuple[list[Triple], list[Triple], list[Triple]]:
    """(the session's own new triples, the backlog, the parent's triples that no longer hold).

    `graph` is the graph as the sessions up to this one left it. Besides its upload, a session learns
    every triple of that graph the parent model lacks — those of sessions whose version was not activated
    (refused by the gate, or overtaken by an activation while it trained) and the parameters earlier
    sessions held out for evaluation — so no accepted triple stays outside the models. It unlearns the
    parent's triples the graph no longer holds (parameters an upload replaced)."""
    known, present, mine = set(parent.triples), set(graph), set(uploaded)
    own = [x for x in dict.fromkeys(uploaded) if x not in known and x in present]
    backlog = [x for x in graph if x not in known and x not in mine]
    removed = [x for x in parent.triples if x not in present]
    return own, backlog, removed


class Stopping(Exception):
    """The trainer was told to stop while a session trained."""


# How often a trained model the database could not take (full, locked) is offered to it again.
STORE_RETRY_S = 5.0


def run_session(db: Database, schema: GraphSchema, settings: Settings, session_id: int,
                stop: threading.Event | None = None) -> None:
    stop = stop or threading.Event()
    row = sessions.get_session(db, session_id)
    attempt = row.attempts  # this trainer's claim: stored only while it still holds the session
    parent_version = registry.active_version(db)
    if parent_version is None:
        sessions.finish(db, session_id, status="failed", error="no active model to continue from")
        return
    parent = registry.load(db, parent_version, schema)
    with db.read() as session:
        graph = [tuple(x) for x in repo.all_triples(session, up_to_session=session_id)]
    own, backlog, removed = what_to_learn(parent, graph, [tuple(t) for t in row.triples_json or []])
    if not (own or backlog or removed):
        sessions.finish(db, session_id, status="succeeded",
                        metrics={"activated": False, "nothing_new": f"model version {parent_version} already holds every triple"})
        log.info("session %s: nothing new for model version %s", session_id, parent_version)
        return
    # Only the session's own upload is held out for evaluation: the backlog goes into training whole.
    train_own, heldout = split_heldout(session_id, own, settings.session_heldout_share)
    train_part = train_own + backlog
    curve: list[list[float]] = []
    beat = _Heartbeat(db, session_id)

    def on_progress(p: Progress) -> None:
        if stop.is_set():
            raise Stopping
        curve.append([p.step, p.loss])
        if time.monotonic() - beat.last > 1.0 or p.step == p.steps:
            beat(progress=0.95 * p.step / p.steps, loss_curve=curve)

    config = replace(parent.training, steps=settings.session_steps, seed=parent.training.seed + session_id)
    try:
        child = continue_session(parent, train_part, config, removed=removed, progress=on_progress)
    except Stopping:
        sessions.requeue_interrupted(db, session_id)
        log.info("session %s: stopped while training; back in the queue, it runs first on the next start", session_id)
        return
    except Exception as exc:  # noqa: BLE001 - a failed session must not take the trainer down
        log.exception("session %s failed", session_id)
        sessions.finish(db, session_id, status="failed", error=f"{type(exc).__name__}: {exc}", loss_curve=curve)
        return
    gone = set(removed)
    earlier = [x for x in parent.triples if x[1] in PARAMETERS and x not in gone]
    sample = random.Random(session_id).sample(earlier, min(settings.remember_sample, len(earlier)))
    description = [x for x in own + backlog if x[1] not in PARAMETERS]
    metrics = evaluate_session(parent, child, heldout, description, sample)
    metrics.update(trained_on_triples=len(train_part), backlog_triples=len(backlog), removed_triples=len(removed))
    child.metrics = metrics
    reasons = gate(metrics, settings.activation_min_rem)
    artifact = registry.Artifact.of(child)
    failing = None  # the problem code of the database's last refusal, logged once per change
    while True:
        try:
            with db.write() as session:
                if not sessions.still_held(session, session_id, attempt):
                    log.warning("session %s: another trainer took it over while this one could not reach the database; "
                                "this one's model is dropped", session_id)
                    return
                version, activated, why_not = registry.add_session_version(
                    session, artifact, parent=parent_version, session_id=session_id, refused="; ".join(reasons))
                done = {**metrics, "activated": activated, **({"not_activated_because": why_not} if why_not else {})}
                sessions.finish_in(session, session_id, status="succeeded", metrics=done, model_version=version,
                                   loss_curve=curve)
            break
        except OperationalError as exc:
            unusable = database_unusable(exc)
            if unusable is None:
                raise
            # The trained model waits in memory rather than be lost and retrained: the database may be full or
            # locked for a while. The heartbeat keeps the claim fresh whenever it can be written; should the claim
            # go stale anyway and another trainer take the session, `still_held` above drops this model.
            if unusable[0] != failing:
                failing = unusable[0]
                log.error("session %s: trained, but the database cannot store its model (%s: %s); keeping it and "
                          "trying again every %g s", session_id, failing, str(exc.orig).strip()[:300], STORE_RETRY_S)
            if stop.wait(STORE_RETRY_S):
                _requeue_stopped(db, session_id)
                return
            beat(progress=0.95, loss_curve=curve)
    if failing:
        log.info("session %s: the database took its model after all", session_id)
    log.info("session %s → model version %s (%s)", session_id, version, "active" if activated else why_not)


def _requeue_stopped(db: Database, session_id: int) -> None:
    try:
        sessions.requeue_interrupted(db, session_id)
    except OperationalError as exc:
        if database_unusable(exc) is None:
            raise
        log.warning("session %s: stopped before the database could take its model; it trains again once its "
                    "heartbeat goes stale", session_id)
        return
    log.warning("session %s: stopped before the database could take its model; back in the queue, it trains again "
                "first on the next start", session_id)


class _Heartbeat:
    """A running session's progress and liveness, written best effort: a database that is full or locked for a
    moment does not fail a session in training (the claim goes stale only if it lasts `trainer_stale_after_s`)."""

    def __init__(self, db: Database, session_id: int):
        self.db, self.session_id, self.last, self.failing = db, session_id, 0.0, False

    def __call__(self, *, progress: float, loss_curve: list) -> None:
        self.last = time.monotonic()
        try:
            sessions.heartbeat(self.db, self.session_id, progress=progress, loss_curve=loss_curve)
        except OperationalError as exc:
            unusable = database_unusable(exc)
            if unusable is None:
                raise
            if not self.failing:
                log.warning("session %s: heartbeat not written (%s); training goes on", self.session_id, unusable[0])
            self.failing = True
            return
        if self.failing:
            log.info("session %s: heartbeat written again", self.session_id)
        self.failing = False


def serve_forever(db: Database, schema: GraphSchema, settings: Settings, stop: threading.Event | None = None) -> None:
    """Claim and run sessions until stopped. SIGTERM/SIGINT interrupt a session in training at its next
    progress report and put it back at the head of the queue (a session can train for longer than the
    supervisor's or the container's stop grace period: killed, it stayed 'running' until its heartbeat went
    stale, and the kill counted as one of its attempts)."""
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    while not stop.is_set():
        try:
            _run_next(db, schema, settings, stop)
        except OperationalError as exc:
            unusable = database_unusable(exc)
            if unusable is None:
                raise
            # A full disk or a locked, restarting database passes: wait for it here rather than crash and be
            # restarted every few seconds with a traceback. A session it interrupted goes back to the queue
            # when its heartbeat goes stale, as after a crash.
            code, _, retry_s = unusable
            log.error("database unusable (%s: %s); trying again in %d s", code, str(exc.orig).strip()[:300], retry_s)
            stop.wait(retry_s)


def _run_next(db: Database, schema: GraphSchema, settings: Settings, stop: threading.Event) -> None:
    for stale in sessions.requeue_stale(db, stale_after_s=settings.trainer_stale_after_s, max_attempts=settings.trainer_max_attempts):
        log.warning("learning session %s: its trainer stopped heart-beating; requeued (or failed after %d attempts)",
                    stale, settings.trainer_max_attempts)
    session_id = sessions.claim_next(db)
    if session_id is None:
        stop.wait(settings.trainer_poll_s)
        return
    log.info("running learning session %s", session_id)
    run_session(db, schema, settings, session_id, stop)


def default_configs(settings: Settings) -> tuple[HakeConfig, TrainConfig]:
    return HakeConfig(dim=settings.dim), TrainConfig(steps=settings.initial_steps)


def ensure_initial_model(db: Database, schema: GraphSchema, settings: Settings, progress=None) -> int | None:
    """Train and activate the first model on the whole graph if there is no model version yet."""
    if registry.count(db) > 0:
        return None
    with db.read() as session:
        triples = repo.all_triples(session)
    hake, training = default_configs(settings)
    started = time.perf_counter()
    state = train_initial(schema, triples, hake, training, progress=progress)
    state.metrics = {"trained_on_triples": len(triples), "train_seconds": round(time.perf_counter() - started, 1)}
    return registry.save_version(db, state, parent=None, session_id=None, activate=True)
