// The socket a page sends hand data on: to the console that served it, reconnecting
// when the console restarts. The page's ?key= (from the tab that opened it) goes along.
// The console answers with the page's status (driving or not, and why; the arm's state),
// shown in the element given (as text: nothing from the socket is read as HTML).
export function handSocket(pageInput, pairing) {
  const holder = { socket: null };
  const status = { connected: false, driving: false, why: "", state: "" };
  window.consolePairing = status;
  const show = () => {
    if (!pairing) return;
    let text;
    let colour;
    if (!status.connected) {
      text = "Not connected to the console (retrying every second)";
      colour = "#b00020";
    } else if (status.input && status.input !== pageInput) {
      text = `Not driving: this console takes ${status.input} input, not ${pageInput}; ` +
        `open its ${status.input} page from the console's tab`;
      colour = "#b00020";
    } else if (!status.driving) {
      text = `Not driving: ${status.why}`;
      colour = "#b00020";
    } else {
      text = "Driving the arm" + (status.message ? ` (${status.message})` : "");
      colour = "#1b6e20";
    }
    pairing.textContent = text;
    pairing.style.color = colour;
  };
  const connect = () => {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/hand${location.search}`);
    holder.socket = socket;
    socket.onopen = () => { status.connected = true; show(); };
    socket.onmessage = (event) => {
      let msg;
      try { msg = JSON.parse(event.data); } catch { return; }
      if (!msg || msg.kind !== "status") return;
      const lock = msg.lock;
      const number = (v) => typeof v === "number" && Number.isFinite(v);
      Object.assign(status, {
        driving: msg.driving === true, why: String(msg.why || ""),
        input: String(msg.input || ""), state: String(msg.state || ""),
        hand: msg.hand === "left" ? "left" : "right",
        message: String(msg.message || ""),
        lock: lock && Array.isArray(lock.offset_mm) && lock.offset_mm.length === 3
          && lock.offset_mm.every(number) && number(lock.radius_mm) ? lock : null,
      });
      show();
    };
    socket.onclose = (event) => {
      status.connected = false;
      status.driving = false;
      if (event.code === 4001) {
        // This page's key is not the console's (said in the status just before): trying
        // it again would only count as another wrong key.
        if (pairing) {
          pairing.textContent = `Not driving: ${status.why || "this page's key is refused"}`;
          pairing.style.color = "#b00020";
        }
        return;
      }
      show();
      setTimeout(connect, 1000);
    };
  };
  show();
  connect();
  return {
    send(message) {
      const s = holder.socket;
      if (!s || s.readyState !== WebSocket.OPEN) return false;
      s.send(JSON.stringify(message));
      return true;
    },
  };
}
