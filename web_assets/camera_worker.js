// The camera's frames, from the socket to a canvas (see console/ui/camera_socket.py for
// the message: u32 header length, the JSON header, the JPEG). Loaded as the worker, and
// by camera.html for cameraDrawer when there is no OffscreenCanvas.
const ARM_RGB = '#3ea8ff';
const TARGET_RGB = '#3dff7a';
const LOG_KEPT = 2000;
const RETRY_MS = 2000;

function cameraDrawer(canvas, url, nextFrame) {
  const ctx = canvas.getContext('2d');
  const log = [];
  let pending = null; // the newest frame not yet drawn (older ones are skipped)
  let busy = false;

  function overlay(h) {
    if (!Array.isArray(h.arm)) return [0, 0];
    ctx.lineWidth = 2.5;
    ctx.lineJoin = 'round';
    ctx.strokeStyle = ARM_RGB;
    ctx.globalAlpha = 0.9;
    for (const run of h.arm) {
      ctx.beginPath();
      run.forEach(([u, v], i) => (i ? ctx.lineTo(u, v) : ctx.moveTo(u, v)));
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    ctx.fillStyle = ARM_RGB;
    for (const [u, v] of h.joints || []) {
      ctx.beginPath();
      ctx.arc(u, v, 2.5, 0, 2 * Math.PI);
      ctx.fill();
    }
    if (Array.isArray(h.target)) {
      ctx.strokeStyle = TARGET_RGB;
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(h.target[0], h.target[1], 7, 0, 2 * Math.PI);
      ctx.stroke();
    }
    return [h.arm.length, Array.isArray(h.target) ? 1 : 0];
  }

  async function draw() {
    if (busy || pending === null) return;
    busy = true;
    const data = pending;
    pending = null;
    try {
      const n = new DataView(data).getUint32(0, true);
      const h = JSON.parse(new TextDecoder().decode(new Uint8Array(data, 4, n)));
      const jpeg = new Blob([new Uint8Array(data, 4 + n)], { type: 'image/jpeg' });
      const bitmap = await createImageBitmap(jpeg);
      if (canvas.width !== bitmap.width || canvas.height !== bitmap.height) {
        canvas.width = bitmap.width;
        canvas.height = bitmap.height;
      }
      ctx.drawImage(bitmap, 0, 0);
      bitmap.close();
      const drawn = overlay(h);
      // Drawn once the next frame is under way: the canvas has gone to the compositor.
      nextFrame(() => {
        log.push([h.seq, h.stamp, Date.now() / 1000, drawn[0], drawn[1]]);
        if (log.length > LOG_KEPT) log.splice(0, log.length - LOG_KEPT);
      });
    } catch (e) {
      // A frame that does not decode is not drawn; the next one may be.
    } finally {
      busy = false;
      if (pending !== null) draw();
    }
  }

  function connect() {
    const ws = new WebSocket(url);
    ws.binaryType = 'arraybuffer';
    ws.onmessage = (m) => {
      if (m.data instanceof ArrayBuffer && m.data.byteLength > 4) {
        pending = m.data;
        draw();
      }
    };
    ws.onclose = () => setTimeout(connect, RETRY_MS);
  }
  connect();
  return { log };
}

if (typeof WorkerGlobalScope !== 'undefined' && self instanceof WorkerGlobalScope) {
  let drawer = null;
  self.onmessage = (e) => {
    if (e.data.start && drawer === null) {
      const next = self.requestAnimationFrame ? (f) => self.requestAnimationFrame(f)
        : (f) => setTimeout(f, 0);
      drawer = cameraDrawer(e.data.canvas, e.data.url, next);
    } else if (e.data.log) {
      self.postMessage(drawer ? drawer.log.slice() : []);
    }
  };
}
