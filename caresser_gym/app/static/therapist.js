/* The therapist's page: the questionnaire, the sessions, the ratings, the history. */
"use strict";

(() => {
  const { api, poll, el } = Caresser;
  const $ = (id) => document.getElementById(id);
  let form = null;        // the questionnaire's questions (GET /api/form)
  let current = null;     // the last state
  let plotVersion = null;
  let poller = { refresh: () => {} };
  let currentRating = null;  // the rating of the robot's current action, if given
  let startedFrom = null;    // the persona the questionnaire started from, if any
  let shownProposal = null;  // the proposal the exercise choice was last set to

  function showError(message) {
    const box = $("error");
    box.hidden = !message;
    box.textContent = message || "";
  }

  async function act(path, body) {
    try {
      showError(null);
      await api(path, body);
    } catch (err) {
      showError(err.message);
    }
  }

  // --- the questionnaire (Fig. 6) ------------------------------------------------------------

  function scoreRadios(name, label) {
    const group = el("fieldset", { className: "score", "data-question": name },
      el("legend", { text: label }));
    const row = el("div", { className: "score-options" });
    for (const option of form.scale) {
      const id = `${name}.${option.score}`.replace(/\./g, "-");
      row.append(el("span", { className: "score-option" },
        el("input", { type: "radio", id, name, value: String(option.score), required: true }),
        el("label", { for: id, title: `${option.label} (p = ${option.probability.toFixed(1)})` },
          el("span", { className: "score-number", text: String(option.score) }),
          el("span", { className: "score-word", text: option.label }))));
    }
    group.append(row);
    return group;
  }

  function buildForm() {
    const rule = $("q-rule");
    for (const r of form.rules) rule.append(el("option", { value: r.key, text: sentence(r.label) }));
    rule.value = "sort_descending_odd";
    const digits = $("q-digits");
    for (const d of form.digits) digits.append(el("option", { value: String(d), text: `${d} digits` }));
    digits.value = "3";
    const groups = $("q-groups");
    for (const group of form.groups) {
      const box = el("fieldset", { className: "group" }, el("legend", { text: group.title }));
      for (const item of group.items) {
        box.append(scoreRadios(`${group.key}.${item.key}`, group.question.replace("{label}", item.label)));
      }
      groups.append(box);
    }
    const offer = form.offer;
    const table = el("table", { className: "table offer" },
      el("caption", { text: offer.question }),
      el("thead", {}, el("tr", {}, el("th", { scope: "col", text: "assistance" }),
        offer.attempts.map((a) => el("th", { scope: "col", text: a.label })))));
    const body = el("tbody");
    for (const level of offer.levels) {
      const row = el("tr", {}, el("th", { scope: "row", text: level.label }));
      for (const attempt of offer.attempts) {
        const name = `${offer.key}.${attempt.key}.${level.key}`;
        const select = el("select", { name, "aria-label": `Offer ${level.label} at ${attempt.label}`, required: true },
          el("option", { value: "", text: "–" }),
          form.scale.map((o) => el("option", { value: String(o.score), text: `${o.score} · ${o.label}` })));
        row.append(el("td", {}, select));
      }
      body.append(row);
    }
    table.append(body);
    groups.append(el("fieldset", { className: "group" }, el("legend", { text: offer.title }),
      el("div", { className: "table-wrap" }, table)));
    $("questionnaire-form").addEventListener("submit", submitForm);
    $("questionnaire-form").addEventListener("change", (event) => { clearMissing(event.target); saveDraft(); });
    $("q-example").addEventListener("click", fillExample);
    const persona = $("q-persona");
    for (const p of form.personas) persona.append(el("option", { value: p.key, text: sentence(p.label) }));
    persona.addEventListener("change", fillPersona);
  }

  function sentence(text) { return text.charAt(0).toUpperCase() + text.slice(1); }

  // --- the questionnaire's draft: kept on the server as the therapist answers ------------------

  let draftTimer = null;
  function saveDraft() {
    window.clearTimeout(draftTimer);
    draftTimer = window.setTimeout(() => {
      api("/api/draft", { draft: readForm().data }).catch(() => {});  // kept best-effort
    }, 400);
  }

  function fillForm(q) {
    startedFrom = q.origin ? q.origin.persona : null;
    $("q-persona").value = startedFrom || "";
    if (q.patient) $("q-patient").value = q.patient;
    if (q.exercise && q.exercise.rule) $("q-rule").value = q.exercise.rule;
    if (q.exercise && q.exercise.digits) $("q-digits").value = String(q.exercise.digits);
    for (const group of form.groups) {
      for (const [key, value] of Object.entries(q[group.key] || {})) {
        const input = document.querySelector(`input[name="${group.key}.${key}"][value="${value}"]`);
        if (input) input.checked = true;
      }
    }
    for (const [att, levels] of Object.entries(q.offer_level || {})) {
      for (const [lev, value] of Object.entries(levels)) {
        const select = document.querySelector(`select[name="offer_level.${att}.${lev}"]`);
        if (select) select.value = String(value);
      }
    }
  }

  function fillExample() {
    fillForm({ ...form.example, patient: $("q-patient").value || "P-001" });
    saveDraft();
  }

  function fillPersona() {
    // The persona's answers, the pseudonym typed so far kept; "none" keeps the answers given.
    const persona = form.personas.find((p) => p.key === $("q-persona").value);
    if (persona) {
      fillForm({ ...persona.answers, patient: $("q-patient").value, origin: { persona: persona.key } });
    } else {
      startedFrom = null;
    }
    saveDraft();
  }

  function readForm() {
    const data = {
      format: form.format,
      patient: $("q-patient").value.trim(),
      exercise: { rule: $("q-rule").value, digits: Number($("q-digits").value) },
    };
    // The server works out which answers were changed from the persona.
    if (startedFrom) data.origin = { persona: startedFrom, edited: [] };
    const missing = [];  // the unanswered questions' elements, in the form's order
    if (!data.patient) missing.push($("q-patient").closest(".field-row"));
    for (const group of form.groups) {
      data[group.key] = {};
      for (const item of group.items) {
        const checked = document.querySelector(`input[name="${group.key}.${item.key}"]:checked`);
        if (checked) data[group.key][item.key] = Number(checked.value);
        else missing.push(document.querySelector(`fieldset[data-question="${group.key}.${item.key}"]`));
      }
    }
    data[form.offer.key] = {};
    for (const attempt of form.offer.attempts) {
      data[form.offer.key][attempt.key] = {};
      for (const level of form.offer.levels) {
        const select = document.querySelector(`select[name="${form.offer.key}.${attempt.key}.${level.key}"]`);
        if (select.value === "") missing.push(select.closest("td"));
        else data[form.offer.key][attempt.key][level.key] = Number(select.value);
      }
    }
    return { data, missing };
  }

  async function submitForm(event) {
    event.preventDefault();
    const { data, missing } = readForm();
    for (const old of document.querySelectorAll("#questionnaire-form .missing")) clearMissing(old);
    if (missing.length) {
      // Each unanswered question says so where it is; the first is brought into view.
      for (const box of missing) {
        box.classList.add("missing");
        box.append(el("p", { className: "field-error", role: "status", text: "Please answer this question." }));
      }
      missing[0].scrollIntoView({ block: "center" });
      const first = missing[0].querySelector("input, select");
      if (first) first.focus({ preventScroll: true });
      $("q-status").textContent = `${missing.length} question${missing.length > 1 ? "s" : ""} still to answer; your answers so far are kept.`;
      saveDraft();
      return;
    }
    $("q-status").textContent = "";
    await act("/api/patient", { questionnaire: data });
  }

  function clearMissing(node) {
    const box = node && node.closest && node.closest(".missing");
    if (!box) return;
    box.classList.remove("missing");
    for (const e of box.querySelectorAll(".field-error")) e.remove();
  }

  // --- rendering -----------------------------------------------------------------------------

  function renderSteps(state) {
    const recommended = state.run.recommended_therapist_sessions;
    const steps = [
      ["Questionnaire", !!state.patient],
      [`Sessions you lead (${state.therapist_sessions} of ${recommended} recommended)`, state.offline_done],
      ["The robot prepares", state.offline_done],
      [`Sessions the robot leads (${state.robot_sessions_done} of ${state.run.planned_sessions} planned)`,
        state.robot_sessions_done >= state.run.planned_sessions],
    ];
    $("steps").replaceChildren(...steps.map(([label, done], i) =>
      el("li", { className: done ? "done" : "", "aria-current": !done && steps.slice(0, i).every((s) => s[1]) ? "step" : null },
        el("span", { className: "step-number", text: done ? "✓" : String(i + 1), "aria-hidden": "true" }),
        el("span", { text: label }), done ? el("span", { className: "visually-hidden", text: " (done)" }) : null)));
  }

  function renderPatient(state) {
    const p = state.patient;
    $("questionnaire-form").hidden = !!p;
    $("patient-section").hidden = !!p && !!state.live;
    $("patient-summary").hidden = !p;
    if (p) {
      $("patient-summary").replaceChildren(
        el("dl", { className: "facts" },
          el("dt", { text: "Patient" }), el("dd", { text: p.name }),
          el("dt", { text: "Exercise" }), el("dd", { text: `${sentence(p.rule_text)}, ${p.digits}-digit tokens` }),
          el("dt", { text: "Rules" }), el("dd", { text: `${p.max_attempts} attempts per token; no move within ${state.run.timeout} s counts as a failed attempt` }),
          el("dt", { className: "detail", text: "Run directory" }), el("dd", { className: "detail", text: state.run.path })));
    }
  }

  function renderControls(state) {
    const can = state.can;
    $("start-therapist").hidden = state.offline_done;
    $("learn-offline").hidden = state.offline_done;
    $("start-therapist").disabled = !can.start_therapist;
    $("learn-offline").disabled = !can.learn_offline;
    $("start-robot").disabled = !can.start_robot;
    $("start-robot").hidden = !state.offline_done;
    // While a session is played, the page shows it alone: no start buttons, no patient card.
    $("session-actions").hidden = !!state.live;
    $("session-help").hidden = !!state.live;
    const next = state.therapist_sessions + state.robot_sessions_done + 1;
    $("start-therapist").textContent = `Start session ${next}: you choose the help`;
    $("start-robot").textContent = `Start session ${next}: the robot chooses the help`;
    const recommended = state.run.recommended_therapist_sessions;
    let help = "";
    if (!state.patient) help = "Fill in the questionnaire first.";
    else if (!state.offline_done) {
      help = state.therapist_sessions
        ? `${state.therapist_sessions} session${state.therapist_sessions > 1 ? "s" : ""} recorded (${recommended} recommended). Record more, or let the robot prepare from them.`
        : "In the first sessions you lead: before each of the patient's moves you choose the help the robot gives.";
    } else help = "The robot chooses the help; after each of its actions, say how much you agree with it.";
    $("session-help").textContent = help;
    if (state.offline_done || !can.learn_offline) $("offline-confirm").hidden = true;
  }

  function exerciseLabel(view, e) {
    const rule = view.rules.find((r) => r.rule === e.rule);
    return `${sentence(rule ? rule.text : e.rule)}, ${e.digits}-digit tokens`;
  }

  function renderExercise(state) {
    // Exercise adaptation: the proposal for the next robot session, why, and the choice.
    const view = state.exercise;
    const box = $("exercise-choice");
    box.hidden = !view || !state.offline_done || !!state.live;
    if (!view) return;
    const rule = $("exercise-rule"), digits = $("exercise-digits");
    if (!rule.options.length) {
      for (const r of view.rules) rule.append(el("option", { value: r.rule, text: sentence(r.text) }));
      for (const d of view.digits) digits.append(el("option", { value: String(d), text: String(d) }));
    }
    const p = view.proposal;
    // Set the choice to the proposal when it changes, never under the therapist's hand.
    const key = JSON.stringify(view.proposed) + (p ? p.reason : "");
    if (key !== shownProposal) {
      shownProposal = key;
      rule.value = view.proposed.rule;
      digits.value = String(view.proposed.digits);
    }
    box.dataset.proposedRule = view.proposed.rule;
    box.dataset.proposedDigits = String(view.proposed.digits);
    if (!p) {
      $("exercise-proposal").textContent = `Proposed: ${exerciseLabel(view, view.proposed)} (the patient's own exercise; the robot proposes a change when the help it can give no longer keeps the patient near their usual performance).`;
      $("exercise-why").textContent = "";
      $("exercise-candidates").replaceChildren();
      return;
    }
    const change = p.changed ? "a change" : "no change";
    $("exercise-proposal").textContent = `Proposed: ${exerciseLabel(view, p.proposed)} (${change}; the last session played ${exerciseLabel(view, p.current)}).`;
    $("exercise-why").textContent = `Why: ${p.reason}.`;
    $("exercise-candidates").replaceChildren(
      el("caption", { text: `Predicted attempts per exercise (target ${p.target.toFixed(2)})` }),
      el("thead", {}, el("tr", {}, ["exercise", "predicted attempts", "distance to the target"]
        .map((h) => el("th", { scope: "col", text: h })))),
      el("tbody", {}, p.candidates.map((c) => el("tr", { "data-rule": c.rule, "data-digits": String(c.digits) },
        el("td", { text: exerciseLabel(view, c) }),
        el("td", { text: c.predicted_attempts.toFixed(2) }),
        el("td", { text: c.gap.toFixed(2) })))));
  }

  function renderJob(state) {
    const job = state.job;
    const box = $("job");
    box.hidden = !job || (job.status === "done" && !state.live && job.elapsed > 0 && job.kind && false);
    if (!job) return;
    box.dataset.status = job.status;
    const what = job.kind === "offline"
      ? "The robot prepares its first sessions"
      : `The robot learns from session ${job.number}`;
    const bar = $("job-bar");
    if (job.status === "running") {
      // The stages of Alg. 3 as the server reports them (networks, GOAL, MCE-IRL, files).
      const index = job.stages.findIndex(([name]) => name === job.stage);
      const stage = index >= 0
        ? `step ${index + 1} of ${job.stages.length}, ${job.stages[index][1]}`
        : "starting";
      const expected = job.expected ? ` (the last update took ${job.expected.toFixed(1)} s)` : "";
      $("job-text").textContent = `${what}… ${job.elapsed.toFixed(0)} s so far${expected}.`;
      $("job-stage").textContent = `Stage: ${stage}.`;
      box.dataset.stage = job.stage || "";
      bar.classList.toggle("indeterminate", index < 0);
      const fraction = index < 0 ? 0 : index / job.stages.length;
      bar.firstElementChild.style.width = index < 0 ? "" : `${(100 * fraction).toFixed(0)}%`;
      if (index >= 0) bar.setAttribute("aria-valuenow", String(Math.round(100 * fraction)));
      else bar.removeAttribute("aria-valuenow");
      bar.hidden = false;
    } else if (job.status === "done") {
      $("job-text").textContent = `${what}: done. The next session uses what it learnt.`;
      $("job-stage").textContent = `Took ${job.elapsed.toFixed(1)} s.`;
      bar.hidden = true;
    } else {
      $("job-text").textContent = `${what}: it failed (${job.error}). Nothing was lost; retry it.`;
      $("job-stage").textContent = "";
      bar.hidden = true;
    }
    $("retry-update").hidden = !(job.status === "failed" && job.kind === "update");
  }

  function cellText(n) { return n ? String(n) : ""; }

  function renderMiniBoard(live) {
    const grid = live.board.grid;
    const a = live.assistance || {};
    const area = new Set((a.area || []).map(([r, c]) => `${r},${c}`));
    const rows = grid.map((row, r) => el("div", { className: "mini-row" },
      row.map((n, c) => {
        const classes = ["mini-cell", r === 0 ? "solution" : ""];
        if (a.row === r && r > 0) classes.push("hl-row");
        if (area.has(`${r},${c}`)) classes.push("hl-area");
        if (a.token && a.token[0] === r && a.token[1] === c) classes.push("hl-token");
        if (a.offered && a.offered[0] === r && a.offered[1] === c) classes.push("hl-offer");
        return el("span", { className: classes.join(" "), text: cellText(n) });
      })));
    $("mini-board").replaceChildren(...rows);
  }

  // Sect. 6.8's report sheet: how much the therapist agrees with the robot's choice.
  const RATING_WORDS = ["", "strongly disagree", "disagree", "neutral", "agree", "strongly agree"];

  function ratingButtons(container, step, given, onRate, { disabled = false, words = true } = {}) {
    const buttons = [1, 2, 3, 4, 5].map((r) => el("button", {
      type: "button", className: `rate${given === r ? " selected" : ""}`, "data-step": String(step), "data-rating": String(r),
      "aria-pressed": given === r ? "true" : "false", disabled,
      "aria-label": `${r} of 5: I ${RATING_WORDS[r]}`, title: `I ${RATING_WORDS[r]}`,
      onclick: () => onRate(r),
    }, el("span", { className: "rate-number", text: String(r) }),
      words ? el("span", { className: "rate-word", text: RATING_WORDS[r] }) : null));
    container.replaceChildren(...buttons);
  }

  function preferredSelect(step, given, closed) {
    // The level the therapist would have given: a correction on the report sheet.
    const select = el("select", {
      className: "preferred", "data-step": String(step), "aria-label": `The level you would have given at move ${step + 1}`,
      disabled: closed || !given, title: given ? "" : "Rate the action first",
    }, levelOptions());
    select.value = given ? given.preferred : "";
    select.addEventListener("change", () => rate(step, Number(given.rating), select.value));
    return select;
  }

  function levelOptions() {
    return [el("option", { value: "", text: "— the same —" }),
      ...form.offer.levels.map((l) => el("option", { value: l.key, text: `${l.key.replace("lev_", "")} · ${l.name}` }))];
  }

  function renderLive(state) {
    const live = state.live;
    $("live").hidden = !live;
    if (!live) return;
    $("paused").hidden = !live.paused;
    $("live-title").textContent = `Session ${live.session}: ${live.kind === "robot" ? "the robot chooses the help" : "you choose the help"}`;
    let status;
    if (live.phase === "done") status = live.kind === "robot" ? (live.closed ? "Finished and closed." : "Finished: complete the report sheet, then close the session.") : "Finished.";
    else status = `Token ${live.board.tokens_placed + 1} of ${live.board.tokens_to_place}, attempt ${live.attempt} of ${live.max_attempts}.`;
    if (live.assistance && live.phase === "await_move") {
      const offer = `${live.assistance.name} (level ${live.assistance.level}): “${live.assistance.utterance}”`;
      status += live.prompt
        ? ` Until ${seconds(live.wait)} s the patient hears “${live.prompt.utterance}”; then, if no token was picked, ${offer}`
        : ` The patient sees ${offer}`;
    }
    if (live.phase === "choose_level") status += live.planned ? " Start the robot's move." : " Choose the help for this move.";
    $("live-status").textContent = status;
    renderMiniBoard(live);
    const choosing = live.kind === "therapist" && live.phase === "choose_level" && !live.paused;
    $("choose-level").hidden = !(live.kind === "therapist" && live.phase !== "done");
    renderWaitChoice(live);
    renderPlan(live);
    $("level-buttons").dataset.step = String(live.step);
    for (const b of $("level-buttons").children) {
      b.disabled = !choosing;
      b.dataset.step = String(live.step);
    }
    const ratings = new Map((live.ratings || []).map((r) => [Number(r.step), r]));
    const closed = !!live.closed;
    const rateBox = $("rate-current");
    rateBox.hidden = live.kind !== "robot" || !live.assistance;
    renderReport(live, ratings);
    if (live.kind === "robot" && live.assistance) {
      const given = ratings.get(live.step);
      currentRating = given ? { step: live.step, rating: Number(given.rating) } : null;
      const preferred = $("preferred-current");
      preferred.disabled = !given;
      // A new move starts blank, focused or not; the same move keeps a choice being made.
      if (preferred.dataset.step !== String(live.step) || document.activeElement !== preferred) {
        preferred.value = given ? given.preferred : "";
      }
      preferred.dataset.step = String(live.step);
      $("rate-current-text").textContent = `Move ${live.step + 1}: the robot chose ${live.assistance.name} (level ${live.assistance.level}). Do you agree?`;
      ratingButtons(rateBox.querySelector(".rating"), live.step, given && Number(given.rating),
        (r) => rate(live.step, r, $("preferred-current").value));
    }
    // The moves table: the log as written, with the ratings of the robot's actions.
    const head = ["move", "token", "attempt", "help given", "result",
      ["stage", "detail"], ["reaction (s)", "detail"], ["placing (s)", "detail"]];
    if (live.timing) head.push("wait (s)", "help offered");
    if (live.kind === "robot") head.push("your rating", "the level you would have given");
    const focused = document.activeElement && document.activeElement.matches("#moves select.preferred")
      ? document.activeElement.dataset.step : null;
    const rows = live.moves.map((m) => {
      const cells = [m.step + 1, m.token + 1, m.attempt, levelText(m.assistance), outcomeText(m.outcome)]
        .map((v) => el("td", { text: String(v) }))
        .concat([m.exercise_state, m.reaction_time.toFixed(2), m.elapsed_time.toFixed(2)]
          .map((v) => el("td", { className: "detail", text: String(v) })));
      if (live.timing) {
        // The log's rule: the move saw the offer when the token was picked at or after the wait.
        const offered = m.reaction_time >= m.wait;
        cells.push(el("td", { text: m.wait.toFixed(1) }),
          el("td", { className: offered ? "" : "not-offered", text: offered ? "yes" : "no: moved first" }));
      }
      if (live.kind === "robot") {
        const box = el("div", { className: "rating small", role: "group", "aria-label": `Rating of move ${m.step + 1}` });
        const given = ratings.get(m.step);
        ratingButtons(box, m.step, given && Number(given.rating), (r) => rate(m.step, r, given ? given.preferred : ""),
          { disabled: closed, words: false });
        cells.push(el("td", {}, box), el("td", {}, preferredSelect(m.step, given, closed)));
      }
      return el("tr", { "data-step": String(m.step) }, cells);
    });
    $("moves").replaceChildren($("moves").querySelector("caption") || el("caption"),
      el("thead", {}, el("tr", {}, head.map((h) => Array.isArray(h)
        ? el("th", { scope: "col", className: h[1], text: h[0] })
        : el("th", { scope: "col", text: h })))),
      el("tbody", {}, rows));
    if (focused !== null) {
      const again = document.querySelector(`#moves select.preferred[data-step="${focused}"]`);
      if (again) again.focus();
    }
    $("abandon").disabled = closed;
  }

  // --- timing: when the help is offered (docs/design/timing.md) --------------------------------

  function seconds(wait) { return String(Number(wait.seconds.toFixed(2))); }

  function waitText(wait) {
    return wait.index === 0 ? "now" : `after ${seconds(wait)} s if the patient has not moved by then`;
  }

  function renderWaitChoice(live) {
    // A timed therapist session: the therapist chooses the wait, then the level.
    const box = $("choose-wait");
    box.hidden = !(live.timing && live.kind === "therapist" && live.phase !== "done");
    if (box.hidden) return;
    const options = $("wait-options");
    const key = live.moments.map((m) => m.seconds).join(",");
    if (options.dataset.key === key) return;  // keep the choice being made
    options.dataset.key = key;
    options.replaceChildren(...live.moments.map((m) => el("label", { className: "wait-option" },
      el("input", { type: "radio", name: "wait", value: m.moment, checked: m.index === 0 }),
      el("span", { text: `Offer ${waitText(m)}` }))));
  }

  function chosenWait() {
    const checked = document.querySelector('#wait-options input[name="wait"]:checked');
    return checked ? checked.value : "now";
  }

  function renderPlan(live) {
    // A timed robot session: the robot's planned level and wait; the therapist starts the
    // move with them, or with another wait.
    const plan = live.planned;
    $("plan").hidden = !plan;
    if (!plan) return;
    const a = plan.assistance;
    $("plan-text").textContent = `Move ${live.step + 1}: the robot plans ${a.name} (level ${a.level}), offered ${waitText(plan.wait)}.`;
    const buttons = $("plan-buttons");
    const key = `${live.session}:${live.step}:${live.paused}`;
    if (buttons.dataset.key === key) return;
    buttons.dataset.key = key;
    buttons.replaceChildren(...live.moments.map((m) => {
      const planned = m.index === plan.wait.index;
      return el("button", {
        type: "button", className: `button ${planned ? "primary" : "secondary"}`, "data-wait": m.moment,
        "data-planned": planned ? "true" : "false", disabled: live.paused,
        onclick: async () => {
          for (const b of buttons.children) b.disabled = true;  // one start per move
          await act("/api/offer", { step: live.step, wait: m.moment });
          for (const b of buttons.children) b.disabled = false;
          poller.refresh();
        },
      }, planned ? `Start: offer ${waitText(m)} (planned)` : `Start, but offer ${waitText(m)}`);
    }));
  }

  function renderReport(live, ratings) {
    // A finished robot session: the therapist completes the report sheet, then closes it.
    const report = live.kind === "robot" && live.phase === "done";
    $("report").hidden = !report;
    if (!report) {
      $("close-confirm").hidden = true;
      return;
    }
    const moves = live.moves.length;
    const rated = live.moves.filter((m) => ratings.has(m.step)).length;
    const corrections = [...ratings.values()].filter((r) => r.preferred).length;
    $("report-count").textContent = `${rated} of ${moves} actions rated, ${corrections} with the level you would have given.`;
    $("close-session").hidden = !!live.closed;
    if (live.closed) $("close-confirm").hidden = true;
    $("report-text").textContent = live.closed
      ? "The report sheet is closed. The robot is learning from this session."
      : "The exercise is over. Rate the robot's actions in the table below (the ones you rated during the session are there) and, where you would have given another level, choose it. Then close the session: the robot learns from the exercise and from your report.";
    $("close-summary").textContent = `Close session ${live.session} with ${rated} of ${moves} actions rated and ${corrections} corrections? The report cannot be changed afterwards. The robot then learns from it; this takes a moment, and the next session uses what it learnt.`;
  }

  function levelText(name) {
    const k = Number(String(name).replace("lev_", ""));
    const level = form.offer.levels[k];
    return level ? `${level.name} (${k})` : String(name);
  }

  function outcomeText(outcome) {
    if (outcome === "timeout") return "no move in time";
    const [kind, speed] = outcome.split("_");
    return `${kind === "correct" ? "correct" : "wrong token"}, ${speed}`;
  }

  async function rate(step, rating, preferred) {
    const level = preferred === "" || preferred === undefined || preferred === null ? null : Number(String(preferred).replace("lev_", ""));
    await act("/api/rate", { step, rating, preferred: level });
  }

  function renderHistory(state) {
    const rows = state.history || [];
    // The clinical columns first; the research ones only with "Show details".
    const columns = [
      ["session", "session"], ["phase", "who chose the help"], ["attempts", "attempts"], ["mistakes", "mistakes"],
      ["timeouts", "no move in time"], ["tokens_by_therapist", "tokens placed for the patient"],
      ["rating", "your mean agreement (1-5)"],
      ["ratings", "actions rated", "detail"], ["mean_level", "mean level", "detail"],
      ["goal_mean_attempts", "expected attempts (simulation)", "detail"], ["tracker_mode", "next: adapts towards", "detail"],
      ["update_seconds", "learning time (s)", "detail"],
    ];
    const who = { therapist: "you", robot: "the robot" };
    const format = (k, v) => (v === null || v === undefined ? "–" : k === "phase" ? who[v] || v
      : typeof v === "number" && !Number.isInteger(v) ? v.toFixed(k === "rating" ? 1 : 2) : String(v));
    const report = (r) => el("td", {}, el("a", {
      href: `/report/${r.session}`, target: "_blank", rel: "noopener", className: "report-link",
      "aria-label": `The report of session ${r.session}, to print`, text: "Report",
    }));
    $("history").replaceChildren($("history").querySelector("caption") || el("caption"),
      el("thead", {}, el("tr", {}, columns.map(([, h, c]) => el("th", { scope: "col", className: c || null, text: h })),
        el("th", { scope: "col", text: "to print" }))),
      el("tbody", {}, rows.length ? rows.map((r) => el("tr", { "data-session": String(r.session) },
        columns.map(([k, , c]) => el("td", { className: c || null, text: format(k, r[k]) })), report(r)))
        : [el("tr", {}, el("td", { colspan: String(columns.length + 1), text: "No session yet." }))]));
    const key = `${rows.length}:${state.robot_sessions_done}:${rows.map((r) => r.rating).join(",")}`;
    $("plot-figure").hidden = !rows.length || !state.run.plots;
    if (rows.length && state.run.plots && key !== plotVersion) {
      plotVersion = key;
      $("plot").src = `/plots/run.png?v=${encodeURIComponent(state.version)}`;
    }
  }

  function render(state) {
    current = state;
    $("run-name").textContent = state.patient ? `Patient ${state.patient.name}` : "New run";
    renderSteps(state);
    renderPatient(state);
    renderControls(state);
    renderExercise(state);
    renderJob(state);
    renderLive(state);
    renderHistory(state);
  }

  // --- wiring ---------------------------------------------------------------------------------

  async function init() {
    form = await api("/api/form");
    buildForm();
    const draft = await api("/api/draft");
    if (draft.draft) fillForm(draft.draft);
    const details = $("show-details");
    details.checked = window.localStorage.getItem("caresser-details") === "on";
    document.body.classList.toggle("details", details.checked);
    details.addEventListener("change", () => {
      document.body.classList.toggle("details", details.checked);
      window.localStorage.setItem("caresser-details", details.checked ? "on" : "off");
    });
    const levels = $("level-buttons");
    for (const level of form.offer.levels) {
      const k = Number(level.key.replace("lev_", ""));
      levels.append(el("button", {
        type: "button", className: "button level", "data-level": String(k),
        onclick: async () => {
          for (const b of levels.children) b.disabled = true;  // one choice per move
          const body = { step: current.live.step, level: k };
          if (current.live.timing) body.wait = chosenWait();
          await act("/api/level", body);
          poller.refresh();
        },
      }, el("span", { className: "level-number", text: String(k) }), el("span", { text: level.name })));
    }
    const preferred = $("preferred-current");
    preferred.append(...levelOptions());
    preferred.addEventListener("change", () => {
      // The level the therapist would have given belongs to the rating (Sect. 6.8's sheet).
      if (currentRating) rate(currentRating.step, currentRating.rating, preferred.value);
    });
    $("start-therapist").addEventListener("click", () => act("/api/session/start", { kind: "therapist" }));
    $("start-robot").addEventListener("click", () => {
      const body = { kind: "robot" };
      if (current && current.exercise) {  // exercise adaptation: the therapist's choice
        body.exercise = { rule: $("exercise-rule").value, digits: Number($("exercise-digits").value) };
      }
      act("/api/session/start", body);
    });
    $("learn-offline").addEventListener("click", () => {
      // Irreversible: say what it does, and how many sessions the paper recorded first.
      const n = current.therapist_sessions, recommended = current.run.recommended_therapist_sessions;
      $("offline-summary").textContent = (n < recommended
        ? `You have led ${n} session${n > 1 ? "s" : ""}; ${recommended} are recommended (the CARESSER study recorded six before the robot took over). `
        : `You have led ${n} sessions. `)
        + "The robot now prepares from your questionnaire and these sessions; the page shows its progress. "
        + "Afterwards you cannot add sessions you lead: the robot chooses the help, you rate each of its actions, and it learns after every session.";
      $("offline-confirm").hidden = false;
      $("offline-yes").focus();
    });
    $("offline-no").addEventListener("click", () => { $("offline-confirm").hidden = true; });
    $("offline-yes").addEventListener("click", async () => {
      $("offline-confirm").hidden = true;
      await act("/api/offline", {});
    });
    $("resume").addEventListener("click", () => act("/api/session/resume", {}));
    $("retry-update").addEventListener("click", () => act("/api/update/retry", {}));
    $("close-session").addEventListener("click", () => { $("close-confirm").hidden = false; $("close-yes").focus(); });
    $("close-no").addEventListener("click", () => { $("close-confirm").hidden = true; });
    $("close-yes").addEventListener("click", async () => {
      $("close-confirm").hidden = true;
      await act("/api/session/close", {});
    });
    $("abandon").addEventListener("click", () => {
      if (window.confirm("Abandon this session? Its moves are kept apart and not used for learning.")) {
        act("/api/session/abandon", {});
      }
    });
    let unreachable = false;
    poller = poll(render, {
      onError: (err) => {
        if (err) showError(`Cannot reach the app (${err.message}); retrying…`);
        else if (unreachable) showError(null);
        unreachable = !!err;
      },
    });
  }

  init().catch((err) => showError(err.message));
})();
