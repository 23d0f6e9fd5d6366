"""Fetch and build the web pages' third-party files into ``web_assets/vendor/`` (set-up
time only: nothing is downloaded at run time).

- MediaPipe's vision tasks (``@mediapipe/tasks-vision`` from npm): the JS bundle and the
  wasm files, from ``web_assets/package.json`` / ``package-lock.json``.
- three.js (``three`` from npm): the headset page's scene (``three.module.js`` and the
  ``three.core.js`` it imports).
- IWER (``iwer``, Meta's WebXR emulation runtime) stays in ``node_modules/``: the tests put
  it into the headset page; the console never serves it.
- The hand-landmarker model: npm ships none, but the PyPI ``mediapipe`` 0.10.21 wheel has
  ``palm_detection_full.tflite`` and ``hand_landmark_full.tflite``; stored uncompressed in
  one zip as ``hand_detector.tflite`` and ``hand_landmarks_detector.tflite`` they are the
  ``hand_landmarker.task`` bundle the browser loads. Only the wheel is downloaded (no
  install).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
VENDOR = HERE / "vendor"
BUILD = HERE.parent / "build"
MEDIAPIPE_WHEEL = "mediapipe==0.10.21"
MODELS = {
    "mediapipe/modules/palm_detection/palm_detection_full.tflite": "hand_detector.tflite",
    "mediapipe/modules/hand_landmark/hand_landmark_full.tflite": "hand_landmarks_detector.tflite",
}


def vision_tasks() -> None:
    subprocess.run(["npm", "ci", "--no-audit", "--no-fund", "--silent"], cwd=HERE, check=True)
    package = HERE / "node_modules" / "@mediapipe" / "tasks-vision"
    out = VENDOR / "mediapipe"
    if out.exists():
        shutil.rmtree(out)
    (out / "wasm").mkdir(parents=True)
    shutil.copy2(package / "vision_bundle.mjs", out / "vision_bundle.mjs")
    for f in (package / "wasm").iterdir():
        shutil.copy2(f, out / "wasm" / f.name)


def three() -> None:
    package = HERE / "node_modules" / "three" / "build"
    out = VENDOR / "three"
    out.mkdir(parents=True, exist_ok=True)
    for name in ("three.module.js", "three.core.js"):
        shutil.copy2(package / name, out / name)


def hand_model() -> None:
    wheels = BUILD / "wheels"
    wheels.mkdir(parents=True, exist_ok=True)
    if not list(wheels.glob("mediapipe-0.10.21-*.whl")):
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps",
                        "--only-binary=:all:", "--quiet", "-d", str(wheels), MEDIAPIPE_WHEEL],
                       check=True)
    wheel = next(wheels.glob("mediapipe-0.10.21-*.whl"))
    task = VENDOR / "hand_landmarker.task"
    tmp = task.with_suffix(".tmp")
    with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as dst:
        for member, name in MODELS.items():
            dst.writestr(zipfile.ZipInfo(name), src.read(member))
    tmp.replace(task)


if __name__ == "__main__":
    VENDOR.mkdir(exist_ok=True)
    vision_tasks()
    three()
    hand_model()
    print(f"built {VENDOR}")
