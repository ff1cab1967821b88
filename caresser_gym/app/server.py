"""The session app's web server (Flask): the therapist's page, the patient's page, a JSON API.

The server holds the state: the run directory (:class:`caresser_gym.app.rundir.Run`), the live
session (:class:`caresser_gym.app.session.LiveSession`) and the background job that runs
Alg. 3 (the offline phase, or the update after a robot session). The pages poll
``GET /api/state`` and post what the therapist and the patient do; every change is written to
the run directory before the answer is sent, so a killed server loses at most the move in
flight.

Safety and privacy:

* bound to 127.0.0.1 by default; requests must name a loopback host (no DNS rebinding);
* bound to any other address, every request needs the access token printed at start (the
  first visit passes ``?token=...``, which becomes an HttpOnly, SameSite=Strict cookie);
* state-changing requests must be JSON (``Content-Type: application/json``) from the same
  origin (scheme, host and port), which a cross-site page cannot send without the server's
  consent; bodies are at most ``MAX_BODY_BYTES``, nested at most ``MAX_JSON_DEPTH`` deep;
* the pages load nothing from elsewhere (a ``default-src 'self'`` Content-Security-Policy),
  and the speech synthesis uses the browser's local voices only;
* the run directory is locked for the lifetime of the server (:mod:`caresser_gym.records.lock`):
  ``caresser update`` refuses it meanwhile, naming this process.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import signal
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
from flask import Flask, Response, jsonify, redirect, render_template, request, send_file, url_for

from caresser_gym.app import core
from caresser_gym.app.adaptation import chosen_exercise, exercise_view
from caresser_gym.app.assistance import LEVEL_NAMES, RULE_TEXT, rule_text
from caresser_gym.app.clinic import Clinic
from caresser_gym.app.core import MOMENTS, Conflict
from caresser_gym.app.messages import Catalogue
from caresser_gym.app.rundir import Run
from caresser_gym.app.session import ROBOT, THERAPIST, LiveSession, Phase
from caresser_gym.personas import PERSONAS, load_persona, with_origin

TOKEN_COOKIE = "caresser_token"
TOKEN_HEADER = "X-Caresser-Token"
MAX_BODY_BYTES = 256 * 1024
"""The largest request body (the questionnaire, the biggest, is about 2 KB)."""
MAX_JSON_DEPTH = 16
"""The deepest nesting of a request's JSON (the questionnaire's is 3)."""


RECOMMENDED_THERAPIST_SESSIONS = 6
"""Therapist sessions before the robot learns its first policy: the paper's therapist
administered the exercise for six sessions (Sect. 6, the human therapist study)."""


class Controller:
    """The app's state and what the therapist and the patient can do to it (thread-safe)."""

    def __init__(self, run: Run, *, plots: bool = True, catalogue: Catalogue | None = None) -> None:
        self.run = run
        self.plots = plots
        self.catalogue = catalogue or Catalogue()  # the patient's language
        self.mutex = threading.RLock()
        self.version = 0
        self.live: LiveSession | None = None
        self.paused = False
        self.job: dict[str, Any] | None = None
        self._thread: threading.Thread | None = None
        self._caresser: core.Caresser | None = None
        self._learner = threading.Lock()  # one user of the loop (and of JAX's compiler) at a time
        self._history: list[dict[str, Any]] | None = None
        self._rows: list[dict[str, Any]] = []  # the summary rows the history shows
        self._generation = 0  # bumped whenever the history changes
        self._plot_lock = threading.Lock()  # one drawing at a time, outside self.mutex
        self._plotted: tuple[int, Path | None] | None = None  # (generation, file) drawn last
        status = run.live_status()
        if status == "saved":  # killed after storing the session, before clearing its journal
            session, _ = run.load_live()
            if session.setup.kind == ROBOT:
                run.close_robot(session)
            run.clear_live()
        elif status == "interrupted":
            self.live, _ = run.load_live()
            self.paused = True
        elif status == "report":  # finished; the therapist completes the report sheet
            self.live, _ = run.load_live()
        elif status == "update":
            self.live, _ = run.load_live()
            self._start_update()
        self._warm_up()

    # --- reading ---------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        with self.mutex:
            q = self.run.questionnaire()
            done = self.run.completed()
            n_therapist = len(self.run.therapist_logs())
            busy = self.live is not None or self._job_running()
            patient = None
            if q is not None:
                patient = {
                    "name": q.patient,
                    "rule": q.rule,
                    "rule_text": rule_text(q.rule),
                    "rule_said": self.catalogue.gettext(rule_text(q.rule)),  # to the patient
                    "digits": q.digits,
                    "n_levels": q.n_levels,
                    "max_attempts": q.max_attempts,
                }
            live = None
            if self.live is not None:
                live = self._said(self.live.to_dict()) | {"paused": self.paused}
                if self.live.setup.kind == ROBOT:
                    live["robot_session"] = self.run.robot_number(self.live.setup)
                    live["ratings"] = self.run.ratings().to_dict("records")
                    live["closed"] = self.run.closed()
            return {
                "version": self.version,
                "run": {
                    "path": str(self.run.path),
                    "seed": self.run.seed,
                    "timeout": self.run.config.timeout,
                    "timing": self.run.timing,
                    "planned_sessions": self.run.planned,
                    "recommended_therapist_sessions": RECOMMENDED_THERAPIST_SESSIONS,
                    "plots": self.plots,
                },
                "patient": patient,
                "therapist_sessions": n_therapist,
                "offline_done": done >= 0,
                "robot_sessions_done": max(done, 0),
                "can": {
                    "create_patient": q is None,
                    "start_therapist": q is not None and done < 0 and not busy,
                    "learn_offline": q is not None and n_therapist > 0 and done < 0 and not busy,
                    "start_robot": done >= 0 and not busy,
                },
                "live": live,
                "exercise": exercise_view(self.run),
                "job": self._job_view(),
                "history": self._history_rows(),
            }

    def _said(self, live: dict[str, Any]) -> dict[str, Any]:
        """The live session's view with the robot's sentences in the patient's language."""
        last = live["last"]
        planned = live["planned"] and live["planned"]["assistance"]
        for a in (live["assistance"], live["prompt"], planned):
            if a is not None:
                a["utterance"] = self.catalogue.text(a["message"], a["args"])
        if last is not None:
            last["feedback"] = self.catalogue.gettext(last["feedback"])
        # the board's own rule: an adapted robot session plays another exercise
        live["board"]["rule_said"] = self.catalogue.gettext(rule_text(live["board"]["rule"]))
        return live

    def _history_rows(self) -> list[dict[str, Any]]:
        if self._history is None:
            rows = self.run.summary_rows()
            self.run.summary()  # summary.csv follows the history
            self._rows = rows
            self._history = [
                {
                    k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                    for k, v in row.items()
                }
                for row in rows
            ]
        return self._history

    def _changed(self, history: bool = False) -> None:
        self.version += 1
        if history:
            self._history = None
            self._generation += 1

    def plot(self) -> Path | None:
        """``plots/run.png`` of the history as it is now (None before the first session).

        Drawn once per change of the history, and outside the global lock: the pages' polls
        go on while matplotlib draws, and repeated requests send the same file.
        """
        with self.mutex:
            self._history_rows()
            generation, rows = self._generation, self._rows
        with self._plot_lock:
            if self._plotted is None or self._plotted[0] != generation:
                self._plotted = (generation, self.run.plot(rows))
            return self._plotted[1]

    # --- the patient ---------------------------------------------------------------------------

    def create_patient(self, data: Any) -> None:
        with self.mutex:
            self.run.create_patient(data)
            self._changed(history=True)
        self._warm_up()

    # --- sessions ------------------------------------------------------------------------------

    def start(self, kind: str, exercise: Any = None) -> None:
        """Start a session of ``kind``; ``exercise``: the therapist's choice for a robot
        session of exercise adaptation (None: the proposal; :mod:`caresser_gym.app.adaptation`)."""
        with self.mutex:
            if self.live is not None:
                raise Conflict("a session is live; finish, resume or abandon it first")
            if self._job_running():
                raise Conflict("the robot is still learning; wait until the update is done")
            if kind not in (THERAPIST, ROBOT):
                raise ValueError(f"kind must be 'therapist' or 'robot', got {kind!r}")
            setup = self.run.next_setup(kind, exercise=chosen_exercise(self.run, kind, exercise))
            policy_path, policy = (None, None) if kind == THERAPIST else self.run.policy_for_next()
            session = LiveSession(setup, policy)
            self.run.start_live(session, policy_path)
            self.live, self.paused = session, False
            if self.job is not None and not self._job_running():
                self.job = None  # its banner belongs to the session before
            self._changed()

    def resume(self) -> None:
        with self.mutex:
            if self.live is None:
                raise Conflict("no session to resume")
            self.paused = False
            self._changed()

    def abandon(self) -> str:
        with self.mutex:
            if self.live is None:
                raise Conflict("no session to abandon")
            if self._job_running() or self.run.closed():
                raise Conflict("the session is closed and the robot is learning from it")
            target = self.run.abandon_live()
            self.live, self.paused = None, False
            self._changed()
            return str(target.relative_to(self.run.path))

    def _playing(self, step: Any) -> LiveSession:
        if self.live is None:
            raise Conflict("no session is live")
        if self.paused:
            raise Conflict("the session is paused; the therapist resumes it")
        if isinstance(step, bool) or not isinstance(step, int):
            raise ValueError(f"step must be the int of the move being played, got {step!r}")
        if step != self.live.step:
            raise Conflict(f"step {step!r} is not the move being played ({self.live.step})")
        return self.live

    def give(self, step: Any, level: Any, wait: Any = "now") -> None:
        with self.mutex:
            self._playing(step).give(level, wait)
            self._changed()

    def offer(self, step: Any, wait: Any = None) -> None:
        """Start a timed robot session's move: the planned wait, or ``wait`` overriding it."""
        with self.mutex:
            session = self._playing(step)
            if session.planned is None:
                raise Conflict("no robot move waits to be started")
            session.offer(wait)
            self._changed()

    def move(self, step: Any, number: Any, reaction_time: Any, elapsed_time: Any) -> dict:
        with self.mutex:
            session = self._playing(step)
            if session.phase is not Phase.AWAIT_MOVE:
                raise Conflict("wait for the assistance before moving a token")
            chosen = self._choice(session)
            row = session.move(number, reaction_time, elapsed_time)
            self._after_move(session, chosen)
            return row

    def time_out(self, step: Any) -> dict:
        with self.mutex:
            session = self._playing(step)
            if session.phase is not Phase.AWAIT_MOVE:
                raise Conflict("no timeout before the assistance is given")
            chosen = self._choice(session)
            row = session.time_out()
            self._after_move(session, chosen)
            return row

    @staticmethod
    def _choice(session: LiveSession):
        """How to make again the therapist's choice for the move being played (his level and
        wait, or the wait he started the robot's move with); None: the policy's alone."""
        wait = MOMENTS[session.moment]
        if session.setup.kind == THERAPIST:
            level = session.assistance.level
            return lambda again: again.give(level, wait)
        if session.setup.timing:
            return lambda again: again.offer(wait)
        return None

    def _after_move(self, session: LiveSession, chosen) -> None:
        """Journal the move just played; ``chosen``: the therapist's choice for it
        (:meth:`_choice`)."""
        try:
            self.run.save_live(session)
        except BaseException:
            # The move is not in the journal: forget it, as if the server had been killed,
            # but keep what the therapist chose for it (the journal holds no choice).
            self.live, _ = self.run.load_live()
            if chosen is not None:
                chosen(self.live)
            raise
        if session.done:
            if session.setup.kind == THERAPIST:
                self.run.finish_therapist(session)
                self.live = None
                self._changed(history=True)
                return
            # A robot session waits for its report sheet: the therapist closes it (close()).
        self._changed()

    def rate(self, step: Any, rating: Any, preferred: Any) -> dict:
        with self.mutex:
            if self.live is None:
                raise Conflict("no robot session is live")
            row = self.run.rate(self.live, step, rating, preferred)
            self._changed()
            return row

    # --- Alg. 3 in the background --------------------------------------------------------------

    def learn_offline(self) -> None:
        with self.mutex:
            if self.live is not None or self._job_running():
                raise Conflict("a session or an update is running")
            if self.run.completed() >= 0:
                raise Conflict("the offline phase is already done")
            n_therapist = len(self.run.therapist_logs())
            if not n_therapist:
                raise ValueError(
                    "record at least one therapist session first (Alg. 3's demonstrations)"
                )

            def work(progress: core.Progress) -> None:
                with self._learner:
                    run = self.run
                    caresser = core.learn_offline(run.path, run.config, run.seed, progress)
                with self.mutex:
                    self._caresser = caresser

            self._start_job("offline", 0, work, n_therapist + 1)

    def close(self) -> None:
        """The therapist closes the finished robot session's report sheet; then Alg. 3 learns
        from the session, its ratings and corrections."""
        with self.mutex:
            live = self.live
            if live is None or live.setup.kind != ROBOT or not live.done:
                raise Conflict("there is no finished robot session to close")
            if self._job_running() or self.run.closed():
                raise Conflict("this session is already closed; the robot is learning from it")
            self.run.close_sheet(live)
            self._start_update()

    def retry_update(self) -> None:
        with self.mutex:
            live = self.live
            if live is None or not live.done or self._job_running() or not self.run.closed():
                raise Conflict("there is no closed robot session waiting for its update")
            self._start_update()

    def _start_update(self) -> None:
        session = self.live
        k = self.run.robot_number(session.setup)

        def work(progress: core.Progress) -> None:
            with self._learner:
                caresser = self._caresser or core.restore(self.run.path, self.run.config)
                try:
                    self.run.learn_robot(caresser, session, progress)
                except BaseException:
                    self._caresser = None  # the files are the truth: rebuild from them next time
                    raise
            with self.mutex:  # ratings may still arrive until the journal is cleared
                self.run.close_robot(session)
                self._caresser = caresser
                self.live = None

        self._start_job("update", k, work, session.setup.session)

    def _warm_up(self) -> None:
        """In the background: rebuild the loop from the run directory and compile MCE-IRL
        (:func:`caresser_gym.app.core.warm_up`), while the patient plays."""

        def target() -> None:
            with self._learner:
                try:
                    questionnaire = self.run.questionnaire()
                    if questionnaire is None:
                        return
                    if self._caresser is None and self.run.completed() >= 0:
                        self._caresser = core.restore(self.run.path, self.run.config)
                    core.warm_up(questionnaire, self.run.config)
                except Exception:  # a failed warm-up only costs time: the update restores
                    traceback.print_exc()

        threading.Thread(target=target, name="caresser-warm-up", daemon=True).start()

    def _start_job(self, kind: str, session: int, work, number: int) -> None:
        """Run ``work`` in the background; ``session``: 0 (offline) or robot session k;
        ``number``: the session number the therapist sees (the log's, counted over all)."""
        expected = self._last_update_seconds()
        self.job = {
            "kind": kind,
            "session": session,
            "number": number,
            "status": "running",
            "started": time.time(),
            "finished": None,
            "expected": expected,
            "error": None,
            "stage": None,
            "stages": [[name, text] for name, text in core.UPDATE_STAGES.items()],
        }
        job = self.job

        def progress(stage: str) -> None:
            with self.mutex:
                job["stage"] = stage
                self._changed()

        def target() -> None:
            try:
                work(progress)
                status, error = "done", None
            except Exception as err:  # shown on the page; the run directory is left as it was
                traceback.print_exc()
                status, error = "failed", f"{type(err).__name__}: {err}"
            with self.mutex:
                job.update(status=status, error=error, finished=time.time())
                self._changed(history=True)
            if self.plots:
                try:
                    self.plot()  # plots/run.png follows the run, as caresser run's does
                except Exception:  # only the picture is missing; the page says so
                    traceback.print_exc()

        self._thread = threading.Thread(target=target, name=f"caresser-{kind}", daemon=True)
        self._changed()
        self._thread.start()

    def busy(self) -> bool:
        """Whether a session is live or an update is running (a clinic keeps this patient
        open until neither is)."""
        with self.mutex:
            return self.live is not None or self._job_running()

    def _job_running(self) -> bool:
        return self.job is not None and self.job["status"] == "running"

    def _job_view(self) -> dict[str, Any] | None:
        if self.job is None:
            return None
        job = dict(self.job)
        end = job["finished"] or time.time()
        job["elapsed"] = end - job.pop("started")
        job.pop("finished")
        return job

    def _last_update_seconds(self) -> float | None:
        done = self.run.completed()
        if done < 0:
            return None
        return self.run.learned(done).get("update_seconds")

    def wait(self, timeout: float | None = None) -> None:
        """Wait for the background job (tests and shutdown)."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout)


# --- the Flask application -----------------------------------------------------------------------


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def create_app(target: Controller | Clinic, *, token: str | None = None) -> Flask:
    """The Flask app over one patient's controller, or a clinic's (its open patient's);
    ``token`` is required on every request when given."""
    clinic = target if isinstance(target, Clinic) else None
    app = Flask(__name__)
    app.config["JSON_SORT_KEYS"] = False
    app.config["MAX_CONTENT_LENGTH"] = MAX_BODY_BYTES  # a body sent without its length
    app.extensions["caresser"] = target

    def ctl() -> Controller:
        """The controller of the patient the pages show."""
        if clinic is None:
            return target
        if clinic.current is None:
            raise Conflict("no patient is open: open one in the patient list")
        return clinic.current

    @app.before_request
    def guard():
        if token is None:
            # Loopback only: refuse a page that reached us through another name (DNS rebinding).
            name = (request.host or "").rsplit(":", 1)[0]
            if not is_loopback(name):
                return _refuse(403, f"host {request.host!r} is not this machine")
        else:
            given = (
                request.args.get("token")
                or request.headers.get(TOKEN_HEADER)
                or request.cookies.get(TOKEN_COOKIE)
                or ""
            )
            if not hmac.compare_digest(given.encode(), token.encode()):
                return _refuse(
                    401, "access token required: open the address that 'caresser app' printed"
                )
            if (
                request.args.get("token")
                and request.method == "GET"
                and not request.path.startswith("/api/")
            ):
                response = redirect(request.path)
                response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="Strict")
                return response
        if request.method == "POST":
            if not request.is_json:
                return _refuse(415, "requests that change the session must be JSON")
            origin = request.headers.get("Origin")
            if origin is not None and origin != f"{request.scheme}://{request.host}":
                return _refuse(403, f"cross-origin request from {origin[:200]!r} refused")
            if (request.content_length or 0) > MAX_BODY_BYTES:  # before reading it
                return _refuse(413, too_large)
        return None

    too_large = f"the request body is larger than {MAX_BODY_BYTES // 1024} KB"

    @app.errorhandler(413)
    def too_large_body(err):  # a body without Content-Length, cut off while read
        return _refuse(413, too_large)

    @app.after_request
    def headers(response: Response) -> Response:
        response.headers["Content-Security-Policy"] = (
            "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
            "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
        )
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["X-Frame-Options"] = "DENY"
        if request.path.startswith(("/api/", "/plots/")):
            response.headers["Cache-Control"] = "no-store"
        return response

    @app.errorhandler(Conflict)
    def conflict(err: Conflict):
        return jsonify(error=str(err)), 409

    @app.errorhandler(ValueError)
    def bad_request(err: ValueError):
        return jsonify(error=str(err)), 400

    @app.get("/")
    def therapist_page():
        if clinic is not None and clinic.current is None:
            return redirect(url_for("clinic_page"))
        return render_template("therapist.html", clinic=clinic is not None)

    @app.get("/patient")
    def patient_page():
        catalogue = target.catalogue
        return render_template(
            "patient.html", language=catalogue.language, messages=catalogue.page()
        )

    @app.get("/report/<int:number>")
    def report(number: int):
        """Session ``number``'s report, to print or save as PDF (the page's print styles)."""
        controller = ctl()
        with controller.mutex:
            data = controller.run.session_report(number)
            plotted = controller.plots and bool(controller.run.summary_rows())
        return render_template(
            "report.html",
            report=data,
            plotted=plotted,
            levels=LEVEL_NAMES,
            rule=rule_text(data["patient"].rule),
            ratings=RATING_WORDS,
            outcome=outcome_text,
            printed=time.strftime("%Y-%m-%d %H:%M"),
        )

    @app.get("/api/state")
    def state():
        if clinic is None:
            return jsonify(target.state())
        controller = clinic.current
        if controller is None:  # the patient's page waits for a patient to be opened
            return jsonify(version=f"closed/{clinic.opened}", patient=None, live=None)
        state = controller.state()
        # Another patient is another series of versions: the pages redraw on a switch.
        state["version"] = f"{clinic.current_id}/{clinic.opened}/{state['version']}"
        return jsonify(state | {"clinic": {"patient_id": clinic.current_id}})

    # --- the clinic's patient list (caresser app --clinic) --------------------------------------

    def the_clinic() -> Clinic:
        if clinic is None:
            raise Conflict("this app serves one run directory (--run), not a clinic (--clinic)")
        return clinic

    @app.get("/clinic")
    def clinic_page():
        the_clinic()
        return render_template("clinic.html")

    @app.get("/api/clinic")
    def clinic_list():
        c = the_clinic()
        with c.mutex:
            return jsonify(patients=c.patients(), archived=c.archived(), open=c.current_id)

    @app.post("/api/clinic/<any(create, open, archive):action>")
    def clinic_action(action: str):
        c = the_clinic()
        patient_id = body().get("id")
        with c.mutex:
            getattr(c, action)(patient_id)
        return jsonify(ok=True)

    @app.get("/api/form")
    def form():
        return jsonify(questionnaire_form())

    def body() -> dict[str, Any]:
        deep = f"the request body is nested deeper than {MAX_JSON_DEPTH} levels"
        try:
            data = json.loads(request.get_data())
        except RecursionError:  # the decoder's own limit, about 1000 levels
            raise ValueError(deep) from None
        except ValueError:  # not JSON, or not UTF-8
            raise ValueError("the request body must be a JSON object") from None
        if not isinstance(data, dict):
            raise ValueError("the request body must be a JSON object")
        if json_depth(data) > MAX_JSON_DEPTH:
            raise ValueError(deep)
        return data

    @app.post("/api/patient")
    def patient():
        # Which answers were changed from a persona is decided here, against the shipped
        # persona, not taken from the browser.
        ctl().create_patient(with_origin(body().get("questionnaire")))
        return jsonify(ok=True)

    @app.get("/api/draft")
    def draft():
        controller = ctl()
        with controller.mutex:
            return jsonify(draft=controller.run.draft())

    @app.post("/api/draft")
    def save_draft():
        data = body().get("draft")
        if not isinstance(data, dict):
            raise ValueError(f"draft must be a JSON object, got {type(data).__name__}")
        controller = ctl()
        with controller.mutex:
            controller.run.save_draft(data)
        return jsonify(ok=True)

    @app.post("/api/session/start")
    def start():
        data = body()
        ctl().start(data.get("kind"), data.get("exercise"))
        return jsonify(ok=True)

    @app.post("/api/session/resume")
    def resume():
        ctl().resume()
        return jsonify(ok=True)

    @app.post("/api/session/abandon")
    def abandon():
        return jsonify(ok=True, kept_in=ctl().abandon())

    @app.post("/api/level")
    def level():
        data = body()
        ctl().give(data.get("step"), data.get("level"), data.get("wait", "now"))
        return jsonify(ok=True)

    @app.post("/api/offer")
    def offer():
        """A timed robot session's move starts: ``wait`` (a moment's name) overrides the
        planned one; absent or null keeps it."""
        data = body()
        ctl().offer(data.get("step"), data.get("wait"))
        return jsonify(ok=True)

    @app.post("/api/move")
    def move():
        data = body()
        row = ctl().move(
            data.get("step"),
            data.get("number"),
            data.get("reaction_time"),
            data.get("elapsed_time"),
        )
        return jsonify(ok=True, row=row)

    @app.post("/api/timeout")
    def timeout():
        return jsonify(ok=True, row=ctl().time_out(body().get("step")))

    @app.post("/api/rate")
    def rate():
        data = body()
        return jsonify(
            ok=True,
            row=ctl().rate(data.get("step"), data.get("rating"), data.get("preferred")),
        )

    @app.post("/api/offline")
    def offline():
        ctl().learn_offline()
        return jsonify(ok=True)

    @app.post("/api/session/close")
    def close():
        ctl().close()
        return jsonify(ok=True)

    @app.post("/api/update/retry")
    def retry():
        ctl().retry_update()
        return jsonify(ok=True)

    @app.get("/plots/run.png")
    def plot():
        controller = ctl()
        if not controller.plots:
            return jsonify(error="plots are off (--no-plots)"), 404
        path = controller.plot()
        if path is None:
            return jsonify(error="no session yet"), 404
        return send_file(Path(path).resolve(), mimetype="image/png", max_age=0)

    return app


RATING_WORDS = ("", "strongly disagree", "disagree", "neutral", "agree", "strongly agree")
"""The report sheet's words for the ratings 1..5 (Sect. 6.8), as the therapist's page shows."""


def outcome_text(outcome: str) -> str:
    """A logged outcome in words: ``correct_fast`` -> ``correct, fast``."""
    if outcome == "timeout":
        return "no move in time"
    kind, speed = outcome.split("_")
    return f"{'correct' if kind == 'correct' else 'wrong token'}, {speed}"


def json_depth(value: Any) -> int:
    """The nesting depth of a parsed JSON value (a scalar is 0), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        children = (
            item.values() if isinstance(item, dict) else item if isinstance(item, list) else ()
        )
        for child in children:
            stack.append((child, depth + 1))
        deepest = max(deepest, depth + (1 if isinstance(item, dict | list) else 0))
    return deepest


def _refuse(status: int, message: str):
    if request.path.startswith("/api/") or request.method == "POST":
        return jsonify(error=message), status
    return Response(
        f"<!doctype html><title>CARESSER</title><p>{message}</p>", status, mimetype="text/html"
    )


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def questionnaire_form() -> dict[str, Any]:
    """The questions of Fig. 6 (Sect. 5.1.2) with Table 3's reading of the scores, and the
    personas a therapist can start from (:mod:`caresser_gym.personas`)."""
    levels = [
        {"key": f"lev_{k}", "name": name, "label": f"lev_{k} · {name}"}
        for k, name in enumerate(LEVEL_NAMES)
    ]
    attempts = [
        {"key": f"att_{k}", "label": f"attempt {k}"}
        for k in range(1, core.DEFAULT_MAX_ATTEMPTS + 1)
    ]
    states = [
        {"key": "beginning", "label": "at the beginning of the exercise (tokens 1-2)"},
        {"key": "middle", "label": "in the middle of the exercise (tokens 3-4)"},
        {"key": "end", "label": "at the end of the exercise (token 5)"},
    ]
    return {
        "format": "caresser-questionnaire/1",
        "scale": [
            {"score": s, "probability": s / core.MAX_SCORE, "label": label}
            for s, label in enumerate(
                [
                    "highly unlikely",
                    "unlikely",
                    "rather unlikely",
                    "rather likely",
                    "likely",
                    "very likely",
                ]
            )
        ],
        "rules": [{"key": key, "label": text} for key, text in RULE_TEXT.items()],
        "digits": [2, 3, 4],
        "example": core.example_questionnaire(),
        "personas": [
            {"key": p.name, "label": p.title, "answers": load_persona(p.name).to_dict()}
            for p in PERSONAS.values()
        ],
        "groups": [
            {
                "key": "correct_at_attempt",
                "title": "Correct move by attempt",
                "question": "How likely is the patient to move the correct token at {label}?",
                "items": attempts,
            },
            {
                "key": "correct_at_state",
                "title": "Correct move by stage of the exercise",
                "question": "How likely is the patient to move the correct token {label}?",
                "items": states,
            },
            {
                "key": "correct_after_level",
                "title": "Correct move after your assistance",
                "question": "How likely is the patient to move the correct token right after you give {label}?",
                "items": levels,
            },
        ],
        "offer": {
            "key": "offer_level",
            "title": "The assistance you would offer",
            "question": "At each attempt, how likely are you to offer each level of assistance?",
            "attempts": attempts,
            "levels": levels,
        },
    }


def serve(
    run_dir: str | Path | None = None,
    *,
    clinic: str | Path | None = None,
    host: str = "127.0.0.1",
    port: int = 8000,
    seed: int = 0,
    config: core.CaresserConfig | None = None,
    quiet: bool = False,
    plots: bool = True,
    language: str = "en",
    announce=None,
) -> None:
    """Lock the run directory (or the clinic folder) and serve the app until interrupted
    (``caresser app --run DIR`` / ``--clinic DIR``)."""
    from werkzeug.serving import make_server

    if (run_dir is None) == (clinic is None):
        raise ValueError("serve one run directory (run_dir) or one clinic folder (clinic)")
    config = config or core.CaresserConfig()
    catalogue = Catalogue(language)  # an unknown language stops here, before the lock
    if announce is None:

        def announce(line: str) -> None:
            print(line, flush=True)

    folder = run_dir if clinic is None else clinic
    with core.acquire_lock(folder, command="caresser app") as held:
        if held.stale is not None:
            announce(
                f"note: took over the lock left by {held.stale.describe()}, which is not running"
            )
        if clinic is None:
            target = Controller(Run(run_dir, seed, config), plots=plots, catalogue=catalogue)
        else:
            target = Clinic(
                clinic, seed, config, plots=plots, catalogue=catalogue, controller=Controller
            )
        token = None if is_loopback(host) else secrets.token_urlsafe(24)
        app = create_app(target, token=token)
        server = make_server(host, port, app, threaded=True)
        if quiet:
            import logging

            logging.getLogger("werkzeug").setLevel(logging.WARNING)
        shown = f"[{host}]" if ":" in host else host
        url = f"http://{shown}:{server.server_port}/"
        suffix = "" if token is None else f"?token={token}"
        what = "run directory" if clinic is None else "clinic"
        announce(f"CARESSER session app for {what} {folder}")
        announce(f"therapist view: {url}{suffix}")
        announce(f"patient view:   {url}patient{suffix}")
        if token is not None:
            announce(f"access token:   {token}  (required on {host}; keep it private)")
        announce("press Ctrl-C to stop; a session in progress is kept and can be resumed")
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, _interrupt)  # stop as cleanly as on Ctrl-C
        try:
            server.serve_forever()  # werkzeug's returns on Ctrl-C (and SIGTERM, above)
        except KeyboardInterrupt:  # one that arrives outside werkzeug's own handler
            pass
        finally:
            announce(f"stopping; the {what} is saved")
            server.server_close()
            if clinic is None:
                target.wait(timeout=600)
            else:
                target.close()  # waits for the open patient's update, releases its lock
