"""Benchmark: ``hmpo view`` recording a 100-frame window of the demo, renders included.

One core (the process pinned to one CPU, OpenCV to one thread). The window is frames 0:100 of
the demo product's first sequence (``data/manifests/demo`` from ``make demo``; without it, the
dataloader benchmark's product). ``seconds_per_100_frames`` is the second of two recordings
into an ``.rrd`` file (the first, ``first_call_s``, also builds the renderer and loads its
compiled kernels: a process's start-up), scaled to 100 frames where the sequence is shorter;
``rrd_bytes_per_frame`` the file's size per frame.
Goal: at most ``GOAL_S`` seconds per 100 frames.

Browser check (where Debian's ``chromium`` is on PATH): the same window served with
``hmpo view --serve``, opened in headless chromium (software WebGL) over the DevTools
protocol and captured once it has drawn (the loading screen holds a handful of colours, a
drawn viewer thousands) and taken in every frame (two screenshots alike), written to
``runs/bench/view.png`` (copied to ``docs/view.png``, the README's screenshot). It takes
tens of seconds of software rasterising, so it lives here and not in the tests.
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import asyncio  # noqa: E402
import base64  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import urllib.request  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.bench_render import _one_core  # noqa: E402

FRAMES = "0:100"
GOAL_S = 10.0
SCREENSHOT = Path("runs/bench/view.png")
BROWSER_TIMEOUT_S = 240.0
WINDOW = (1600, 900)
DRAWN_COLOURS = 2000  # distinct colours of a drawn viewer; the loading screen has < 100


def _manifests(tmp: Path) -> Path:
    from bench.bench_dataloader import _product

    return _product(tmp)[1]


def _record(manifests: Path, out: Path) -> tuple[float, int]:
    """Seconds to record the window into ``out`` and the frames it held."""
    from hmpo.viewer.cli import APPLICATION_ID
    from hmpo.viewer.dataset_view import parse_frames, record_dataset
    from hmpo.viewer.rerun_sdk import import_rerun

    rr = import_rerun()
    start = time.perf_counter()
    rec = rr.RecordingStream(APPLICATION_ID)
    rec.save(out)
    view = record_dataset(rr, rec, manifests, frames=parse_frames(FRAMES))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - start, len(view.frame_indices)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def _colours(png: bytes) -> int:
    return len(np.unique(_decode(png).reshape(-1, 3), axis=0))


def _alike(a: bytes, b: bytes) -> bool:
    # The latency readout in the top bar changes every second; the views are what matter,
    # and a few pixels (a cursor, an animated control) may differ.
    changed = np.abs(_decode(a)[40:].astype(int) - _decode(b)[40:]).max(axis=-1) > 8
    return float(changed.mean()) < 0.005


async def _capture(debug_port: int, url: str, deadline: float) -> tuple[bytes, int]:
    import aiohttp

    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{debug_port}/json/list") as r:
                pages = [p for p in json.load(r) if p["type"] == "page"]
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(pages[0]["webSocketDebuggerUrl"], max_msg_size=0) as ws:
            calls = iter(range(1, 1 << 30))

            async def call(method: str, **params) -> dict:
                n = next(calls)
                await ws.send_json({"id": n, "method": method, "params": params})
                while True:
                    message = json.loads((await ws.receive()).data)
                    if message.get("id") == n:
                        return message.get("result", {})

            async def screenshot() -> tuple[bytes, int]:
                png = base64.b64decode((await call("Page.captureScreenshot"))["data"])
                return png, _colours(png)

            await call("Page.navigate", url=url)
            previous = None
            while True:
                await asyncio.sleep(5.0)
                png, colours = await screenshot()
                # Drawn, and every frame ingested (the viewer then rests on the last frame:
                # two screenshots alike), or out of time.
                if colours >= DRAWN_COLOURS and previous is not None and _alike(previous, png):
                    return png, colours
                if time.monotonic() > deadline:
                    return png, colours
                previous = png


def browser_check(manifests: Path) -> dict:
    """Serve the window, open it in headless chromium, keep the screenshot once drawn."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        return {"browser_check": "skipped: no chromium on PATH (apt-get install chromium)"}
    start = time.monotonic()
    view = subprocess.Popen(
        [sys.executable, "-m", "hmpo.cli", "view", str(manifests), "--frames", FRAMES, "--serve"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    browser = None
    try:
        url = None
        for line in view.stdout:
            if "web viewer at" in line:
                url = line.split(" at ", 1)[1].strip()
            if "serving until" in line:
                break
        if url is None:
            raise RuntimeError("hmpo view --serve printed no URL")
        debug_port = _free_port()
        profile = tempfile.mkdtemp(prefix="hmpo-chromium-")
        browser = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", f"--window-size={WINDOW[0]},{WINDOW[1]}",
             f"--remote-debugging-port={debug_port}", f"--user-data-dir={profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        png, colours = asyncio.run(_capture(debug_port, url, start + BROWSER_TIMEOUT_S))
        drawn = colours >= DRAWN_COLOURS
        if drawn:
            from hmpo.atomic import atomic_write_bytes

            atomic_write_bytes(SCREENSHOT, png)
        return {
            "browser_check": "drawn" if drawn else "not drawn in time",
            "browser_seconds": time.monotonic() - start,
            "browser_colours": colours,
        }
    finally:
        for proc in (browser, view):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=30)


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        manifests = _manifests(Path(tmp))
        out = Path(tmp) / "view.rrd"
        with _one_core():
            first, _ = _record(manifests, out)
            seconds, frames = _record(manifests, out)
        per_100 = seconds * 100 / frames
        figures = {
            "frames": frames,
            "first_call_s": first,
            "seconds_per_100_frames": per_100,
            "goal_s": GOAL_S,
            "within_goal": per_100 <= GOAL_S,
            "rrd_bytes_per_frame": out.stat().st_size / frames,
        }
        figures.update(browser_check(manifests))
    return figures


if __name__ == "__main__":
    from bench.run import print_figures

    print_figures("view", run())
