// The vehicle's camera in the console's panel: a worker takes the frames on the camera's
// socket and draws them on an OffscreenCanvas, so a page whose main thread is busy drawing
// the 3D view (software compositing, without a GPU) does not hold them up. Without
// OffscreenCanvas (an old browser) the same code draws on this thread.
(() => {
  const canvas = document.getElementById('camera');
  const key = new URLSearchParams(location.search).get('key') || '';
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  const url = `${scheme}://${location.host}/frames?key=${encodeURIComponent(key)}`;
  if (canvas.transferControlToOffscreen && typeof Worker !== 'undefined') {
    const offscreen = canvas.transferControlToOffscreen();
    const worker = new Worker('camera_worker.js');
    worker.postMessage({ start: true, canvas: offscreen, url }, [offscreen]);
    // [seq, taken (s), drawn (s), arm runs drawn, target drawn] of the newest frames drawn
    // (bench camera and the tests read it).
    window.cameraLog = () => new Promise((resolve) => {
      worker.addEventListener('message', (e) => resolve(e.data), { once: true });
      worker.postMessage({ log: true });
    });
  } else {
    const drawer = cameraDrawer(canvas, url, requestAnimationFrame.bind(window));
    window.cameraLog = () => Promise.resolve(drawer.log.slice());
  }
})();
