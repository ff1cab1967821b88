/* The patient's page (a tablet): the board, the robot's assistance, touch to move a token.
   The page reports what was touched and the reaction times it measured; the server applies the
   exercise's rules and answers with the new board. */
"use strict";

(() => {
  const { api, poll, el } = Caresser;
  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(window.location.search);
  const FEEDBACK_MS = Number(params.get("feedback_ms") ?? 1800);
  // The page's sentences in the patient's language (caresser_gym/app/messages.py).
  const MESSAGES = JSON.parse($("messages").textContent);
  const LANGUAGE = document.documentElement.lang;
  function t(id, args = {}) {
    return (MESSAGES[id] || id).replace(/\{(\w+)\}/g, (all, name) => (name in args ? String(args[name]) : all));
  }

  let state = null;        // the last server state
  let shownKey = null;     // which move's assistance is on screen
  let shownAt = null;      // when it was shown (performance.now(), ms)
  let picked = null;       // {number, at}
  let timer = null;        // the timeout of the move on screen
  // A timed move (docs/design/timing.md) prompts the turn until its wait, then offers the help
  // if no token is picked; a token picked before then means the patient moves on their own.
  let offerShown = false;  // the move's help is on screen
  let offerTimer = null;   // the moment of the offer
  let offerDue = false;    // the moment came while a token was held: offer it if put back
  let sending = false;
  let feedbackFor = null;  // the step whose feedback was last shown
  let feedbackUntil = 0;
  let hadSession = false;  // a session was on screen at the last state
  let finished = false;    // ...and has ended since
  let speech = window.localStorage.getItem("caresser-speech") === "on";

  // --- speech (browser synthesis, local voices only: nothing leaves the machine) -------------

  function speak(text) {
    if (!speech || !("speechSynthesis" in window) || !text) return;
    const voices = window.speechSynthesis.getVoices().filter((v) => v.localService && v.lang.startsWith(LANGUAGE));
    if (!voices.length) return;
    window.speechSynthesis.cancel();
    const utterance = new SpeechSynthesisUtterance(text);
    utterance.voice = voices[0];
    utterance.rate = 0.9;
    window.speechSynthesis.speak(utterance);
  }

  function renderSpeechToggle() {
    // A switch that says its state (not an action): "Voice: on" / "Voice: off".
    const button = $("speech-toggle");
    button.setAttribute("aria-checked", speech ? "true" : "false");
    $("speech-state").textContent = speech ? t("on") : t("off");
  }

  // --- the board -------------------------------------------------------------------------------

  function clearTimer() {
    if (timer !== null) window.clearTimeout(timer);
    timer = null;
  }

  function endMove() {
    clearTimer();
    if (offerTimer !== null) window.clearTimeout(offerTimer);
    offerTimer = null;
    offerDue = false;
  }

  function showOffer() {
    // The move's help: its utterance and (drawBoard) its gesture.
    const live = state.live;
    const utter = $("utterance");
    offerShown = true;
    utter.textContent = live.assistance.utterance;
    utter.dataset.level = String(live.assistance.level);
    utter.dataset.step = String(live.step);
    utter.dataset.offered = "true";
    speak(live.assistance.utterance);
  }

  function offerAtMoment(key) {
    offerTimer = null;
    if (shownKey !== key || offerShown) return;
    if (picked) {
      offerDue = true;  // holding a token picked before the moment: not yet a move
      return;
    }
    showOffer();
    drawBoard();
  }

  function startTimer(remainingMs) {
    clearTimer();
    const live = state.live;
    const step = live.step;
    timer = window.setTimeout(() => report("/api/timeout", { step }), Math.max(remainingMs, 0));
  }

  async function report(path, body) {
    if (sending) return;
    sending = true;
    endMove();
    try {
      await api(path, body);
    } catch (err) {
      $("patient-status").textContent = err.status === 409 ? "" : t("Connection problem: {error}", { error: err.message });
    } finally {
      sending = false;
      picked = null;
      shownKey = null;
      refreshSoon();
    }
  }

  let refreshSoon = () => {};

  function pick(number) {
    if (!canMove()) return;
    const now = performance.now();
    if (picked && picked.number === number) {
      picked = null;  // put back: the clock of the timeout goes on
      const left = state.live.timeout * 1000 - (now - shownAt);
      startTimer(left);
      if (offerDue) {  // the moment passed while the token was held: the patient has not moved
        offerDue = false;
        showOffer();
      }
    } else {
      picked = { number, at: now };
      clearTimer();
    }
    drawBoard();
  }

  function place() {
    if (!canMove() || !picked) return;
    const now = performance.now();
    const body = {
      step: state.live.step,
      number: picked.number,
      reaction_time: (picked.at - shownAt) / 1000,
      elapsed_time: (now - picked.at) / 1000,
    };
    report("/api/move", body);
  }

  function canMove() {
    const live = state && state.live;
    return !!live && !live.paused && live.phase === "await_move" && shownKey === moveKey(live) && !sending;
  }

  function moveKey(live) {
    return `${live.kind}:${live.session}:${live.step}`;
  }

  function drawBoard() {
    const live = state && state.live;
    const board = $("board");
    if (!live) {
      board.replaceChildren();
      return;
    }
    const grid = live.board.grid;
    const showing = shownKey === moveKey(live) && offerShown ? live.assistance : null;
    const a = showing || {};
    const area = new Set((a.area || []).map(([r, c]) => `${r},${c}`));
    const active = canMove();
    const cells = [];
    grid.forEach((row, r) => row.forEach((n, c) => {
      const classes = ["cell", r === 0 ? "solution" : "tokens"];
      if (a.row === r && r > 0) classes.push("hl-row");
      if (area.has(`${r},${c}`)) classes.push("hl-area");
      const isToken = a.token && a.token[0] === r && a.token[1] === c;
      const isOffer = a.offered && a.offered[0] === r && a.offered[1] === c;
      if (isToken) classes.push("hl-token");
      if (isOffer) classes.push("hl-offer");
      let content;
      if (r === 0) {
        const slot = live.board.slot;
        if (n) {
          content = el("span", { className: "token placed", text: String(n), "aria-label": t("Placed token {n}", { n }) });
        } else if (slot && slot[1] === c) {
          content = el("button", {
            type: "button", id: "slot-next", className: `slot next${picked ? " ready" : ""}`,
            disabled: !(active && picked),
            "aria-label": picked ? t("Place token {n} here", { n: picked.number }) : t("The next place of the solution row"),
            onclick: place,
          }, el("span", { text: picked ? t("Place here") : String(c + 1) }));
        } else {
          content = el("span", { className: "slot", "aria-hidden": "true", text: String(c + 1) });
        }
      } else if (n) {
        const isPicked = picked && picked.number === n;
        const label = isOffer ? t("Token {n}, offered to you", { n })
          : isToken ? t("Token {n}, the correct one", { n }) : t("Token {n}", { n });
        content = el("button", {
          type: "button", className: `token${isPicked ? " picked" : ""}${isOffer ? " offered" : ""}`,
          "data-number": String(n), "data-row": String(r), "data-col": String(c),
          "aria-pressed": isPicked ? "true" : "false", "aria-label": label, disabled: !active,
          onclick: () => pick(n),
        }, String(n));
        if (state.live.last && state.live.last.number === n && !state.live.last.correct && feedbackFor === state.live.last.step && performance.now() < feedbackUntil) {
          content.classList.add("returned");
        }
      } else {
        content = el("span", { className: "empty", "aria-hidden": "true" });
      }
      cells.push(el("div", { className: classes.join(" "), "data-row": String(r), "data-col": String(c) }, content));
    }));
    board.replaceChildren(...cells);
    board.dataset.step = String(live.step);
  }

  // --- the flow of a move --------------------------------------------------------------------

  function render(next) {
    state = next;
    const live = state.live;
    const rule = $("rule");
    const utter = $("utterance");
    if (!state.patient) {
      rule.textContent = t("Waiting for the session to start");
    } else {
      rule.textContent = t("Place the first five tokens in the top row, from the left: {rule}.", { rule: live ? live.board.rule_said : state.patient.rule_said });
    }
    if (!live) {
      endMove();
      shownKey = null;
      picked = null;
      if (hadSession) finished = true;
      hadSession = false;
      utter.textContent = finished ? t("Well done! The exercise is finished.") : t("Hello! The exercise will start soon.");
      utter.dataset.level = "";
      utter.dataset.step = "";
      utter.dataset.offered = "";
      $("patient-status").textContent = "";
      drawBoard();
      return;
    }
    hadSession = true;
    finished = false;
    if (live.paused) {
      endMove();
      shownKey = null;
      picked = null;
      utter.textContent = t("Let's take a short break. The therapist will continue the exercise.");
      utter.dataset.level = "";
      utter.dataset.step = "";
      utter.dataset.offered = "";
      $("patient-status").textContent = t("Paused");
      drawBoard();
      return;
    }
    const last = live.last;
    if (last && feedbackFor !== last.step) {
      // The robot's answer to the last move first (Table 1, appraisal), then the assistance.
      feedbackFor = last.step;
      feedbackUntil = performance.now() + FEEDBACK_MS;
      utter.textContent = last.feedback;
      utter.dataset.level = "";
      utter.dataset.step = "";
      utter.dataset.offered = "";
      speak(last.feedback);
      shownKey = null;
      drawBoard();
      window.setTimeout(() => render(state), FEEDBACK_MS);
      return;
    }
    if (performance.now() < feedbackUntil) return;  // the feedback is still on screen
    const key = moveKey(live);
    if (live.phase === "await_move" && live.assistance) {
      if (shownKey !== key) {
        endMove();
        shownKey = key;
        shownAt = performance.now();
        picked = null;
        offerShown = false;
        if (live.prompt) {  // a later offer: the turn until the moment
          utter.textContent = live.prompt.utterance;
          utter.dataset.level = "";
          utter.dataset.step = String(live.step);
          utter.dataset.offered = "false";
          speak(live.prompt.utterance);
          offerTimer = window.setTimeout(() => offerAtMoment(key), live.wait.seconds * 1000);
        } else {
          showOffer();
        }
        startTimer(live.timeout * 1000);
      }
      $("patient-status").textContent = t("Token {n} of {total}", { n: live.board.tokens_placed + 1, total: live.board.tokens_to_place });
    } else if (live.phase === "choose_level") {
      endMove();
      shownKey = null;
      utter.textContent = t("Please wait for the therapist.");
      utter.dataset.level = "";
      utter.dataset.step = "";
      utter.dataset.offered = "";
      $("patient-status").textContent = t("Token {n} of {total}", { n: live.board.tokens_placed + 1, total: live.board.tokens_to_place });
    } else if (live.phase === "done") {
      endMove();
      shownKey = null;
      utter.textContent = last ? last.feedback : t("Congratulations, you have finished the exercise!");
      utter.dataset.level = "";
      utter.dataset.step = "";
      utter.dataset.offered = "";
      $("patient-status").textContent = t("Finished");
    }
    drawBoard();
  }

  $("speech-toggle").addEventListener("click", () => {
    speech = !speech;
    window.localStorage.setItem("caresser-speech", speech ? "on" : "off");
    renderSpeechToggle();
    if (speech) speak($("utterance").textContent);
  });
  renderSpeechToggle();
  const poller = poll(render, { interval: 300, onError: (err) => {
    if (err) $("patient-status").textContent = t("Reconnecting…");
  } });
  refreshSoon = () => poller.refresh();
})();
