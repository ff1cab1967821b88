/* Shared helpers of the CARESSER pages: the JSON API and polling. The pages only display the
   server's state and report what was touched: the exercise's rules run on the server. */
"use strict";

const Caresser = (() => {
  async function api(path, body) {
    const options = body === undefined
      ? { credentials: "same-origin", cache: "no-store" }
      : {
          method: "POST",
          credentials: "same-origin",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify(body),
        };
    const response = await fetch(path, options);
    let data = null;
    try { data = await response.json(); } catch (err) { data = null; }
    if (!response.ok) {
      const error = new Error((data && data.error) || `${response.status} ${response.statusText}`);
      error.status = response.status;
      throw error;
    }
    return data;
  }

  /* Call render(state) whenever the server's state changes; ping offline/online status. */
  function poll(render, { interval = 400, onError = () => {} } = {}) {
    let version = null;
    let stopped = false;
    async function tick() {
      if (stopped) return;
      try {
        const state = await api("/api/state");
        onError(null);
        if (state.version !== version || state.job && state.job.status === "running") {
          version = state.version;
          render(state);
        }
      } catch (err) {
        onError(err);
      }
      setTimeout(tick, interval);
    }
    tick();
    return {
      refresh: async () => { version = null; },
      stop: () => { stopped = true; },
    };
  }

  function el(tag, attrs = {}, ...children) {
    const node = document.createElement(tag);
    for (const [key, value] of Object.entries(attrs)) {
      if (value === null || value === undefined || value === false) continue;
      if (key === "className") node.className = value;
      else if (key === "text") node.textContent = value;
      else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
      else node.setAttribute(key, value === true ? "" : value);
    }
    for (const child of children.flat()) {
      if (child !== null && child !== undefined) node.append(child);
    }
    return node;
  }

  return { api, poll, el };
})();
