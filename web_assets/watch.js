// The console tab's watch: sent by the console to each signed-in tab and run in its page
// (console/web/watch_socket.py says why). It reports to the control loop's own socket the
// tick this page shows, ten times a second while it is visible, so that the loop holds the arm
// when the tab in control stops showing fresh state (its tab hidden or throttled, its
// browser frozen, a connection stalled), and sends the emergency stop there too, so that
// Escape and the E-stop button stop the arm even when the console's UI process is frozen.
// It pins the arm's state and a stop button at the view's bottom left.
(() => {
  const CONFIG = __CONFIG__;  // {"url": "ws://host:port/watch", "key": "..."}
  const REPORT_EVERY_MS = 100;
  const STALE_MS = 1000;  // the page shows nothing new for this long: it says so
  if (window.consoleWatch) window.consoleWatch.stop();  // a newer script replaces the old

  let ws = null;
  let stopped = false;
  let backoffMs = 200;
  let shown = null;  // the newest stamp this page shows
  let shownChangedAt = performance.now();
  let loop = null;  // the loop's newest word on its socket: {state, message, tick, since}
  const log = { reports: 0, estops: 0, opened: 0, closed: 0, refused: 0 };

  function connect() {
    if (stopped) return;
    const socket = new WebSocket(`${CONFIG.url}?key=${encodeURIComponent(CONFIG.key)}`);
    ws = socket;
    socket.onopen = () => { backoffMs = 200; log.opened += 1; };
    socket.onmessage = (e) => {
      try { loop = JSON.parse(e.data); } catch (err) { /* not the loop's: ignored */ }
    };
    socket.onclose = (e) => {
      log.closed += 1;
      if (ws === socket) ws = null;
      if (stopped) return;
      // 4001: the tab is gone (or its key never known): this script is done.
      if (e.code === 4001) { log.refused += 1; return; }
      setTimeout(connect, backoffMs);
      backoffMs = Math.min(backoffMs * 2, 2000);
    };
  }

  function send(message) {
    if (ws && ws.readyState === WebSocket.OPEN) {
      ws.send(JSON.stringify(message));
      return true;
    }
    return false;
  }

  function estop() {
    log.estops += 1;
    if (send({ estop: true })) return;
    // No socket to the loop: the panel's own button, through the UI process.
    const panelStop = Array.from(document.querySelectorAll("button")).find((b) =>
      b !== stopButton && b !== pinnedStop && /EMERGENCY STOP \(Esc\)/.test(b.textContent || ""));
    if (panelStop) panelStop.click();
  }

  // What this page shows: the stamp the console draws with every snapshot.
  function readShown() {
    const el = document.querySelector("[data-console-shown]");
    const value = el ? parseFloat(el.getAttribute("data-console-shown")) : NaN;
    return Number.isFinite(value) ? value : null;
  }

  // A banner of the page's own when the console's display stops updating: the arm
  // holds, and the stop is here (the panel's controls go through the frozen part).
  const banner = document.createElement("div");
  banner.setAttribute("role", "alert");
  banner.style.cssText = "position:fixed;left:0;right:0;top:0;z-index:100000;display:none;" +
    "background:#c62828;color:#fff;font:600 16px sans-serif;padding:10px 14px;";
  const bannerText = document.createElement("span");
  const stopButton = document.createElement("button");
  stopButton.textContent = "EMERGENCY STOP";
  stopButton.style.cssText = "margin-left:12px;font:700 16px sans-serif;padding:6px 14px;" +
    "background:#fff;color:#c62828;border:0;border-radius:4px;cursor:pointer;";
  stopButton.addEventListener("pointerdown", (e) => { e.preventDefault(); estop(); });
  banner.append(bannerText, stopButton);
  document.body.appendChild(banner);

  function showBanner(now) {
    // Only while the loop itself is there to stop the arm (a loop that is down is the
    // console's own red banner).
    const live = ws !== null && ws.readyState === WebSocket.OPEN;
    const stale = live && shown !== null && now - shownChangedAt > STALE_MS;
    if (stale) {
      const said = loop && loop.state === "estop" ? "Emergency stop applied." :
        "The arm holds.";
      bannerText.textContent = "The console's display has stopped updating. " + said +
        " Escape stops the arm.";
    }
    banner.style.display = stale ? "block" : "none";
  }

  // The arm's state and a stop, pinned at the view's bottom left (clear of viser's notices
  // at the top, above its axes) whatever the panel shows or how far it is scrolled: the
  // state in its colour (red: stopped for a fault or the stop; amber: holding for the
  // operator; green: following), as the loop says it.
  const pinned = document.createElement("div");
  pinned.setAttribute("role", "status");
  pinned.setAttribute("data-console-pinned", "");
  pinned.style.cssText = "position:fixed;left:12px;bottom:64px;z-index:99999;display:flex;" +
    "align-items:center;gap:10px;padding:6px 8px 6px 12px;border-radius:6px;" +
    "background:#555;color:#fff;font:700 15px sans-serif;box-shadow:0 1px 4px #0006;";
  const pinnedState = document.createElement("span");
  pinnedState.textContent = "No word from the control loop";
  const pinnedStop = document.createElement("button");
  pinnedStop.textContent = "STOP (Esc)";
  pinnedStop.title = "Emergency stop: straight to the control loop";
  pinnedStop.style.cssText = "font:700 15px sans-serif;padding:6px 14px;background:#fff;" +
    "color:#c62828;border:2px solid #c62828;border-radius:4px;cursor:pointer;";
  pinnedStop.addEventListener("pointerdown", (e) => { e.preventDefault(); estop(); });
  pinned.append(pinnedState, pinnedStop);
  document.body.appendChild(pinned);

  function showPinned() {
    const live = ws !== null && ws.readyState === WebSocket.OPEN;
    const said = live && loop ? (CONFIG.states || {})[loop.state] : null;
    pinnedState.textContent = said ? said.title : "No word from the control loop";
    pinned.style.background = said ? said.colour : "#555";
    pinned.setAttribute("data-state", said && loop ? loop.state : "");
  }

  // Ten times a second while the page is visible: the stamp it shows now. A hidden tab
  // (and the background tabs browsers throttle) says nothing, nor a frozen browser; a
  // stalled connection to the console leaves the stamp old.
  function tick() {
    if (stopped) return;
    const now = performance.now();
    const value = readShown();
    if (value !== shown) { shown = value; shownChangedAt = now; }
    if (document.visibilityState === "visible" && shown !== null && send({ shown })) {
      log.reports += 1;
    }
    showBanner(now);
    showPinned();
  }

  // Escape anywhere (text fields too), and the panel's own E-stop button: to the loop
  // directly, besides viser's own path through the UI process.
  function onKey(e) {
    if (e.key === "Escape") estop();
  }
  function onPointer(e) {
    const button = e.target && e.target.closest ? e.target.closest("button") : null;
    if (button && button !== stopButton && button !== pinnedStop &&
        /EMERGENCY STOP/.test(button.textContent || "")) {
      estop();
    }
  }
  window.addEventListener("keydown", onKey, true);
  document.addEventListener("pointerdown", onPointer, true);

  window.consoleWatch = {
    log,
    loop: () => loop,
    shown: () => shown,
    stop() {
      stopped = true;
      clearInterval(timer);
      window.removeEventListener("keydown", onKey, true);
      document.removeEventListener("pointerdown", onPointer, true);
      banner.remove();
      pinned.remove();
      if (ws) ws.close(1000, "replaced");
    },
  };
  const timer = setInterval(tick, REPORT_EVERY_MS);
  connect();
})();
