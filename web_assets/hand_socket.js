// The socket a page sends hand data on: to the console that served it, reconnecting
// when the console restarts. The page's ?key= (from the tab that opened it) goes along.
export function handSocket() {
  const holder = { socket: null };
  const connect = () => {
    holder.socket = new WebSocket(`ws://${location.host}/hand${location.search}`);
    holder.socket.onclose = () => setTimeout(connect, 1000);
  };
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
