"""The meshcat viewer (`retargetkit compare`) and the run report (`retargetkit report`, the core's
retargetkit.evaluation.report), in real headless Chromium.

Chromium (Debian package ``chromium``, listed in .ci/apt-packages.txt) is
driven over the DevTools protocol: pages are loaded, the viewer's
JavaScript (``viewer.scene_tree``, ``viewer.animator``) is queried, and
screenshots are checked by pixel statistics and by the colours of the
human and the robots in their own screen columns. The live test checks
that the meshcat server listens on 127.0.0.1 only and that no server
process is left after Ctrl-C or after its parent is killed.
"""

from __future__ import annotations

import base64
import contextlib
import html.parser
import io
import json
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import default_sigint

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "examples" / "quickstart.yaml"
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--disable-quic", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
SIZE = (1280, 800)
SHOTS = Path(os.environ.get("RETARGETKIT_TEST_SHOTS", "")) if os.environ.get("RETARGETKIT_TEST_SHOTS") else None

needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (apt-get install chromium; it is in .ci/apt-packages.txt)")


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "retargetkit.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def short(*more: str) -> list[str]:
    """3 s of the quickstart with its two IK retargeters (the viewer is the subject here, not the gan)."""
    return ["--set", "source.stop=3", "--set", "retargeters=[{type: mink}, {type: placo}]", *more]


# -- a small DevTools-protocol client -------------------------------------------------------------
class Chromium:
    """Headless Chromium with one page, driven through its DevTools websocket."""

    def __init__(self, url: str, size=SIZE):
        websocket = pytest.importorskip("websocket", reason="websocket-client is in the test extra")
        self.profile = tempfile.mkdtemp(prefix="rk-chromium-")
        self.proc = subprocess.Popen(
            [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0",
             f"--window-size={size[0]},{size[1]}", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            port = self._port()
            page = None
            deadline = time.monotonic() + 20
            while page is None and time.monotonic() < deadline:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                    page = next((t for t in json.load(r) if t.get("type") == "page"), None)
                time.sleep(0.05)
            assert page is not None, "chromium opened no page"
            self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=60, suppress_origin=True)
            self.n = 0
            self.events: list[dict] = []
            self.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1,
                      mobile=False)
        except BaseException:
            self.close()
            raise

    def _port(self) -> int:
        f = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if f.is_file() and f.read_text().strip():
                return int(f.read_text().split()[0])
            if self.proc.poll() is not None:
                raise RuntimeError(f"chromium exited with {self.proc.returncode}")
            time.sleep(0.05)
        raise RuntimeError("chromium did not open its DevTools port")

    def call(self, method: str, **params):
        self.n += 1
        self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if "method" in msg:
                self.events.append(msg)
            if msg.get("id") == self.n:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    def js(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails'].get('exception', r['exceptionDetails'])}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with contextlib.suppress(RuntimeError):
                v = self.js(expression)
                if v:
                    return v
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {expression}")

    def screenshot(self, name: str | None = None) -> np.ndarray:
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if SHOTS is not None and name:
            SHOTS.mkdir(parents=True, exist_ok=True)
            (SHOTS / f"{name}.png").write_bytes(data)
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)  # renderer / GPU helpers of this browser only
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# -- scene checks ---------------------------------------------------------------------------------
FIGURES_JS = """(() => {
  const rk = viewer.scene_tree.children.meshcat && viewer.scene_tree.children.meshcat.children.retargetkit;
  if (!rk) return null;
  const names = Object.keys(rk.children);
  const out = {names: names, screen: {}, meshes: {}};
  for (const n of names) {
    const obj = rk.children[n].object;
    const v = obj.getWorldPosition(obj.position.clone());
    const p = v.clone().project(viewer.camera);
    out.screen[n] = (p.x + 1) / 2;
    let count = 0;
    obj.traverse(o => { if (o.isMesh) count++; });
    out.meshes[n] = count;
  }
  return out;
})()"""


def hue_masks(img: np.ndarray) -> dict[str, np.ndarray]:
    """Pixels of the human's cyan and the robot arms' red (left) and green (right)."""
    from PIL import Image

    hsv = np.asarray(Image.fromarray(img).convert("HSV")).astype(float)
    h, s, v = hsv[..., 0] * 360 / 255, hsv[..., 1] / 255, hsv[..., 2] / 255
    return {
        "cyan": (h > 185) & (h < 205) & (s > 0.8) & (v > 0.35),
        "red": ((h < 15) | (h > 350)) & (s > 0.45) & (v > 0.3),
        "green": (h > 115) & (h < 155) & (s > 0.4) & (v > 0.25),
    }


def check_picture(img: np.ndarray, figures: dict, robots: list[str]) -> dict:
    """The canvas is not blank, and each figure's screen column shows its colours (and not the others')."""
    gray = img.mean(axis=2)
    assert gray.std() > 15, f"blank-looking canvas (grey std {gray.std():.1f})"
    colours = len(np.unique(img.reshape(-1, 3)[::7], axis=0))
    assert colours > 200, f"only {colours} distinct colours: no shaded 3D scene"
    names = ["human"] + [f"robot_{r}" for r in robots]
    xs = [figures["screen"][n] * img.shape[1] for n in names]
    assert xs == sorted(xs), f"figures not left to right: {dict(zip(names, xs))}"
    edges = [0] + [int((a + b) / 2) for a, b in zip(xs, xs[1:])] + [img.shape[1]]
    masks = hue_masks(img)
    counts = {n: {k: int(m[:, edges[i]:edges[i + 1]].sum()) for k, m in masks.items()} for i, n in enumerate(names)}
    assert counts["human"]["cyan"] > 400, counts
    assert counts["human"]["red"] + counts["human"]["green"] < 0.05 * counts["human"]["cyan"], counts
    for n in names[1:]:
        assert counts[n]["red"] > 150 and counts[n]["green"] > 150, counts  # both arms of a Torobo
        assert counts[n]["cyan"] < 0.1 * counts["human"]["cyan"], counts
    return counts


# -- fixtures -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def static_page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compare") / "compare.html"
    r = cli("compare", str(QUICKSTART), *short(), "--static", str(out), "--traces")
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}" in r.stdout
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A 3 s run of the quickstart pipeline: files sink + a small kinematic MuJoCo contact sheet."""
    d = tmp_path_factory.mktemp("run")
    r = cli("run", str(QUICKSTART), *short(
        "--set", f"sinks[0].dir={d}", "--set", "sinks[1].render=false",
        "--set", f"sinks[1].contact_sheet={d}/contact_sheet.png", "--set", "sinks[1].frames=4",
        "--set", "sinks[1].width=320", "--set", "sinks[1].height=240", "--set", "sinks[1].mode=kinematic"),
        "--quiet")
    assert r.returncode == 0, r.stderr
    return d


def _commands(page: Path) -> list[dict]:
    import umsgpack

    text = page.read_text()
    m = re.search(r"var commands = (\[.*?\]);", text, re.S)
    assert m, "no embedded command list"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(m.group(1))]


# -- compare: the static page ---------------------------------------------------------------------
def test_static_html_is_self_contained_and_embeds_the_animation(static_page):
    text = static_page.read_text()
    assert "MeshCat.Viewer" in text and "three" in text.lower()  # the viewer JavaScript is inline
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text), "the page loads something remotely"
    assert "<script src" not in text
    cmds = _commands(static_page)
    kinds = [c["type"] for c in cmds]
    assert kinds[-1] == "set_animation" and kinds.count("set_animation") == 1  # animation last, after its objects
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert any(p.startswith("/meshcat/retargetkit/human/") for p in objects)
    for name in ("mink", "placo"):
        assert any(p.startswith(f"/meshcat/retargetkit/robot_{name}/bodies/") for p in objects)
        assert f"/meshcat/retargetkit/robot_{name}/label" in objects
        assert any(p.startswith(f"/meshcat/retargetkit/robot_{name}/traces/") for p in objects)
    clips = cmds[-1]["animations"]
    paths = {c["path"] for c in clips}
    assert any("/robot_mink/bodies/left_arm.link_7" in p for p in paths)
    assert any("/robot_placo/bodies/right_arm.link_7" in p for p in paths)
    assert any("/human/bones/" in p for p in paths)
    frames = {len(t["keys"]) for c in clips for t in c["clip"]["tracks"]}
    assert frames == {75}, frames  # 3 s of the 50 fps clip at 25 keyframes/s, every track the same length
    fps = {c["clip"]["fps"] for c in clips}
    assert fps == {25.0}
    # every MJCF geom of the visual groups became a meshcat object (no geom type left out)
    geoms = [p for p in objects if "/robot_mink/bodies/" in p]
    import mujoco

    from retargetkit.robots.bundle import get_robot

    m = get_robot("torobo").kinematics.model
    visual = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and m.geom_group[g] <= 2]
    assert len(geoms) == len(visual)
    kinds = {int(m.geom_type[g]) for g in visual}
    assert int(mujoco.mjtGeom.mjGEOM_CAPSULE) in kinds and int(mujoco.mjtGeom.mjGEOM_CYLINDER) in kinds


@needs_chromium
def test_static_page_renders_in_chromium(static_page):
    with Chromium(static_page.as_uri()) as b:
        b.call("Network.enable")
        b.call("Page.reload", ignoreCache=True)
        assert b.wait_for("typeof retargetkit !== 'undefined' && retargetkit.ready === true")
        urls = [e["params"]["request"]["url"] for e in b.events if e["method"] == "Network.requestWillBeSent"]
        assert urls and all(u.split(":", 1)[0] in ("file", "data", "blob") for u in urls), urls  # works offline
        fig = b.wait_for(FIGURES_JS)
        assert sorted(fig["names"]) == ["floor", "human", "robot_mink", "robot_placo"]
        assert [n for n in fig["names"] if n == "human"] == ["human"]
        assert len([n for n in fig["names"] if n.startswith("robot_")]) == 2
        assert fig["meshes"]["robot_mink"] == fig["meshes"]["robot_placo"] > 30
        anim = b.js("({n: viewer.animator.actions.length, d: viewer.animator.duration})")
        assert anim["n"] > 50 and abs(anim["d"] - 74 / 25) < 1e-3
        hand = ("(() => { const o = viewer.scene_tree.children.meshcat.children.retargetkit.children"
                ".robot_mink.children.bodies.children['left_arm.link_7'].object;"
                " const v = o.getWorldPosition(o.position.clone()); return [v.x, v.y, v.z]; })()")
        b.js("viewer.animator.pause(); viewer.animator.seek(0); true")
        time.sleep(0.3)
        at0, img0 = b.js(hand), b.screenshot("static_t0")
        b.js("viewer.animator.seek(1.5); true")  # meshcat's time scrubber calls seek()
        time.sleep(0.3)
        at15, img15 = b.js(hand), b.screenshot("static_t1.5")
        assert np.linalg.norm(np.subtract(at15, at0)) > 0.2  # the arm rose: the animation drives the bodies
        changed = (np.abs(img15.astype(int) - img0.astype(int)).max(axis=2) > 30).mean()
        assert changed > 0.005, f"only {changed:.2%} of the pixels changed between t = 0 and 1.5 s"
        check_picture(img0, fig, ["mink", "placo"])
        check_picture(img15, fig, ["mink", "placo"])


# -- compare: the live server ---------------------------------------------------------------------
class LiveCompare:
    """`retargetkit compare --no-open --port-check` as a subprocess, its stdout read line by line."""

    def __init__(self, *extra: str, pipeline: Path = QUICKSTART, options: list[str] | None = None):
        options = short() if options is None else options
        self.proc = subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "compare", str(pipeline), *options,
                                      "--no-open", "--port-check", "--duration", "120", "--quiet", *extra],
                                     cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     preexec_fn=default_sigint)
        self.lines: queue.Queue = queue.Queue()
        self.out: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        self.url, self.server_pid = self._wait_url()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.out.append(line.rstrip())
            self.lines.put(line.rstrip())

    def _wait_url(self):
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                if self.proc.poll() is not None:
                    raise AssertionError(f"compare exited: {self.proc.stderr.read()}")
                continue
            m = re.match(r"meshcat viewer: (\S+)\s+\(server pid (\d+);", line)
            if m:
                return m.group(1), int(m.group(2))
        raise AssertionError(f"no viewer URL in {self.out}")

    def stop(self, sig=signal.SIGINT) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=20)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def server_processes(parent_pid: int) -> list[int]:
    """Running meshcat servers started by ``parent_pid`` (zombies do not count)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
            if b"retargetkit_meshcat.server" in cmd and str(parent_pid).encode() in cmd and state != "Z":
                out.append(int(d.name))
    return out


def gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return True
        if state == "Z":  # exited; waiting for a reaper that is not us
            return True
        time.sleep(0.05)
    return False


def _outbound_ip() -> str | None:
    with contextlib.suppress(OSError), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("192.0.2.1", 9))  # no packet is sent for UDP connect
        ip = s.getsockname()[0]
        return None if ip.startswith("127.") else ip
    return None


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs Linux /proc to list the server's sockets")
@needs_chromium
def test_live_viewer_localhost_only_and_shut_down_on_ctrl_c():
    from retargetkit_meshcat.server import listening_sockets

    live = LiveCompare()
    try:
        assert live.url.startswith("http://127.0.0.1:") and live.url.endswith("/static/")
        assert any(line.startswith("port check ok") for line in live.out), live.out
        socks = listening_sockets(live.server_pid)
        assert len(socks) >= 2 and all(a == "127.0.0.1" for a, _ in socks), socks
        port = int(live.url.split(":")[2].split("/")[0])
        assert port in {p for _, p in socks}
        ip = _outbound_ip()
        if ip is not None:  # the web server must not answer on the machine's network address
            with socket.socket() as s:
                s.settimeout(2)
                assert s.connect_ex((ip, port)) != 0, f"meshcat answers on {ip}:{port}"
        with Chromium(live.url) as b:
            # the server streams the scene over the websocket: wait until both robots are complete
            fig = b.wait_for(f"(() => {{ const f = {FIGURES_JS}; return f && f.names.length >= 4 && "
                             "f.meshes.robot_placo > 30 && f.meshes.robot_placo == f.meshes.robot_mink ? f : null; })()",
                             timeout=40)
            assert sorted(fig["names"]) == ["floor", "human", "robot_mink", "robot_placo"]
            b.wait_for("viewer.animator.actions.length > 50")
            b.js("viewer.animator.pause(); viewer.animator.seek(1.5); true")
            time.sleep(0.5)
            check_picture(b.screenshot("live_t1.5"), fig, ["mink", "placo"])
        compare_pid = live.proc.pid
        assert server_processes(compare_pid) == [live.server_pid]
    finally:
        rc = live.stop(signal.SIGINT)  # Ctrl-C
    assert rc == 0, live.proc.stderr.read()
    assert any(f"meshcat server (pid {live.server_pid}) stopped" in line for line in live.out), live.out
    assert gone(live.server_pid), f"meshcat server {live.server_pid} still running"
    assert server_processes(compare_pid) == []


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs Linux /proc")
def test_server_exits_when_compare_is_killed():
    """meshcat's server runs in its own session and would outlive a killed parent; ours watches it."""
    live = LiveCompare()
    try:
        assert not gone(live.server_pid, timeout=0.2)
        live.proc.kill()  # SIGKILL: no cleanup code runs in compare
        live.proc.wait(timeout=10)
        assert gone(live.server_pid, timeout=10), f"meshcat server {live.server_pid} outlived its killed parent"
        assert server_processes(live.proc.pid) == []
    finally:
        live.stop()
        with contextlib.suppress(ProcessLookupError):
            if not gone(live.server_pid, timeout=0):
                os.kill(live.server_pid, signal.SIGKILL)


# -- report ---------------------------------------------------------------------------------------
class _Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables: list[str] = []
        self.images: dict[str, str] = {}
        self.headers: list[str] = []
        self._th = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append(a.get("id", ""))
        elif tag == "img":
            self.images[a.get("id", "")] = a.get("src", "")
        elif tag == "th" and self.tables and self.tables[-1] == "summary":
            self._th = True

    def handle_endtag(self, tag):
        if tag == "th":
            self._th = False

    def handle_data(self, data):
        if self._th:
            self.headers.append(data)


def test_files_sink_writes_targets_and_ee(run_dir):
    for name in ("mink", "placo"):
        folder = run_dir / name
        assert {"joints.csv", "motion.bvh", "metrics.json", "targets.csv", "ee.csv", "contact_sheet.png"} <= {
            p.name for p in folder.iterdir()}
        joints = (folder / "joints.csv").read_text().splitlines()
        assert joints[0].startswith("time,torso/joint_1,")  # unchanged contract
        ee = (folder / "ee.csv").read_text().splitlines()
        assert ee[0] == "time," + ",".join(f"{r}_{a}" for r in ("head", "left_hand", "right_hand") for a in "xyz")
        targets = (folder / "targets.csv").read_text().splitlines()
        assert targets[0].startswith("time,torso_x,torso_y,torso_z,head_x")
        assert len(ee) == len(targets) == len(joints) == 151


def test_report_has_every_table_and_plot(run_dir, tmp_path):
    from PIL import Image

    out = tmp_path / "report"
    r = cli("report", str(run_dir), "--out", str(out))
    assert r.returncode == 0, r.stderr
    page = _Page()
    page.feed((out / "index.html").read_text())
    assert page.tables == ["summary", "metrics-mink", "metrics-placo"]
    head = " ".join(page.headers)
    for col in ("head limb-relative (cm, as eval)", "left_hand limb-relative", "right_hand limb-relative",
                "left_hand orientation", "head vs own targets", "left_hand vs own targets", "right_hand vs own targets",
                "joint-limit violations", "velocity violations",
                "jerk", "self-collision", "compute (frames/s)"):
        assert col in head, head
    expected = {"plot-ee-head", "plot-ee-left_hand", "plot-ee-right_hand", "plot-error",
                "plot-joints-mink", "plot-joints-placo", "sheet-mink", "sheet-placo"}
    assert set(page.images) == expected
    for name, src in page.images.items():
        assert src.startswith("data:image/png;base64,"), name  # self-contained
        img = np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).convert("L"))
        assert img.shape[0] >= 100 and img.std() > 10, f"{name} looks empty"
    md = (out / "report.md").read_text()
    assert md.count("| mink |") == 1 and md.count("| placo |") == 1
    for f in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / f).is_file(), f
    assert len(re.findall(r"!\[", md)) == len(expected)
    if CHROMIUM is not None:  # and it renders: every image decoded by the browser
        with Chromium((out / "index.html").as_uri(), size=(1200, 900)) as b:
            imgs = b.wait_for("document.readyState === 'complete' && [...document.images].every(i => i.complete)"
                              " ? [...document.images].map(i => [i.id, i.naturalWidth]) : null")
            assert {i for i, _ in imgs} == expected and all(w > 300 for _, w in imgs)
            assert b.js("document.querySelectorAll('table').length") == 3
            b.screenshot("report")


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode != 0
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    return lines[0]


def test_bad_input_one_clear_line(tmp_path):
    line = _one_error_line(cli("report", str(tmp_path / "nope")))
    assert "no such run directory" in line
    (tmp_path / "empty" / "something").mkdir(parents=True)
    line = _one_error_line(cli("report", str(tmp_path / "empty")))
    assert "no retargeter outputs" in line and "joints.csv" in line
    p = tmp_path / "none.yaml"
    p.write_text(f"source: {{type: bvh, path: {ROOT / 'retargetkit/data/demo.bvh'}}}\nrobot: torobo\nretargeters: []\n")
    line = _one_error_line(cli("compare", str(p), "--static", str(tmp_path / "x.html")))
    assert "retargeters" in line and "at least one retargeter" in line
    line = _one_error_line(cli("compare", str(p), "--no-open", "--duration", "1"))
    assert "at least one retargeter" in line
    assert not (tmp_path / "x.html").exists()


def test_report_cycle_error_column_and_partial_outputs(run_dir, tmp_path):
    """A gan-like folder with a cycle error in metrics.json and no targets.csv / ee.csv."""
    from retargetkit.evaluation.report import write_report

    run = tmp_path / "run"
    shutil.copytree(run_dir / "mink", run / "mink")
    shutil.copytree(run_dir / "mink", run / "gan")
    for f in ("targets.csv", "ee.csv", "contact_sheet.png"):
        (run / "gan" / f).unlink()
    m = json.loads((run / "gan" / "metrics.json").read_text())
    m["gan"] = {"cycle_error_mm": 12.345}
    (run / "gan" / "metrics.json").write_text(json.dumps(m))
    index = write_report(run)
    assert index == run / "report" / "index.html"
    page = _Page()
    page.feed(index.read_text())
    assert page.tables == ["summary", "metrics-gan", "metrics-mink"]
    assert "cycle error" in " ".join(page.headers)
    text = index.read_text()
    assert "gan.cycle_error_mm 12.35" in text and "no targets.csv / ee.csv" in text
    assert {"plot-joints-gan", "plot-joints-mink", "sheet-mink", "plot-error"} <= set(page.images)
    assert "sheet-gan" not in page.images


@needs_chromium
def test_compare_on_the_g1_upper_bundle_renders(tmp_path):
    """The compare viewer on a robot drafted by `robot init --upper-body` (primitive geometry, no meshes)."""
    out = tmp_path / "g1_upper.html"
    r = cli("compare", str(QUICKSTART), *short("--set", "robot=g1_upper"), "--static", str(out))
    assert r.returncode == 0, r.stderr
    objects = {c["path"] for c in _commands(out) if c["type"] == "set_object"}
    assert any("/robot_mink/bodies/left_wrist_yaw_link/" in p for p in objects)
    with Chromium(out.as_uri()) as b:
        assert b.wait_for("typeof retargetkit !== 'undefined' && retargetkit.ready === true")
        fig = b.wait_for(FIGURES_JS)
        assert sorted(fig["names"]) == ["floor", "human", "robot_mink", "robot_placo"]
        assert fig["meshes"]["robot_mink"] == fig["meshes"]["robot_placo"] > 20


def test_report_reads_live_joints_and_keeps_its_old_import_path(run_dir, tmp_path):
    """A live recording's joints.csv (a last seq column) is read by the one run-folder reader; the report's
    former home in the meshcat plugin still imports, as the core's package."""
    import warnings

    from retargetkit.evaluation import report
    from retargetkit.evaluation.report import load_run

    run = tmp_path / "live"
    shutil.copytree(run_dir / "mink", run / "mink")
    lines = (run / "mink" / "joints.csv").read_text().splitlines()
    (run / "mink" / "joints.csv").write_text(
        "\n".join([lines[0] + ",seq"] + [f"{row},{i}" for i, row in enumerate(lines[1:])]) + "\n")
    (entry,) = load_run(run)
    assert "seq" not in entry.joint_names and entry.q.shape == (150, len(entry.joint_names))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from retargetkit_meshcat.report import load_run as old

    assert old is load_run is report.load_run


# -- the whole body: a floating-base robot walks ---------------------------------------------------
WALK_CLIP = ("data", "human", "bandai2", "dataset-2_walk_active_001.bvh")
WALK_SECONDS = 3


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    """3 s of a Bandai walk on the whole G1 (floating base) by two mink retargeters: the files sink's run
    folder (``run/``) and the static compare page (``walk.html``) of the same pipeline."""
    from conftest import shared_path

    clip = shared_path(*WALK_CLIP)
    d = tmp_path_factory.mktemp("walk")
    pipe = d / "walk.yaml"
    pipe.write_text(f"source: {{type: bvh, path: {clip}, stop: {WALK_SECONDS}}}\nrobot: g1\n"
                    "retargeters: [{type: mink}, {type: mink, name: mink_b}]\n"
                    f"sinks: [{{type: files, dir: {d / 'run'}}}]\n")
    r = cli("run", str(pipe), "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    r = cli("compare", str(pipe), "--static", str(d / "walk.html"), "--traces", timeout=300)
    assert r.returncode == 0, r.stderr
    return d


def _tracks(cmds: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """The animation's tracks: node path -> property ('position', 'quaternion') -> ``(F, k)`` values."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for clip in cmds[-1]["animations"]:
        for t in clip["clip"]["tracks"]:
            keys = sorted(t["keys"], key=lambda k: k["time"])
            out.setdefault(clip["path"], {})[t["name"].lstrip(".")] = np.array([k["value"] for k in keys])
    return out


def _set_translation(cmds: list[dict], path: str) -> np.ndarray:
    """The translation of the last set_transform of ``path`` (meshcat sends column-major 4x4 matrices)."""
    m = [c["matrix"] for c in cmds if c["type"] == "set_transform" and c["path"] == path][-1]
    return np.array(m, dtype=float).reshape(4, 4).T[:3, 3]


def _points(cmds: list[dict], path: str) -> np.ndarray:
    """``(N, 3)`` vertex positions of a set_object geometry (a line set, the floor grid)."""
    obj = next(c for c in cmds if c["type"] == "set_object" and c["path"] == path)["object"]
    arr = obj["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(getattr(arr, "data", arr), dtype=np.float32).reshape(-1, 3)


def test_compare_walks_a_floating_base_robot_along_its_root_path(walk):
    from retargetkit.formats.runfolder import read_joints_csv

    cmds = _commands(walk / "walk.html")
    tracks = _tracks(cmds)
    traj = read_joints_csv(walk / "run" / "mink" / "joints.csv")
    assert traj.has_root and traj.n_frames == 30 * WALK_SECONDS
    base = "/meshcat/retargetkit"
    pelvis = {n: tracks[f"{base}/robot_{n}/bodies/pelvis"] for n in ("mink", "mink_b")}
    # every frame of the 30 fps clip is a keyframe, and the pelvis body is the root pose of that frame
    assert {len(v) for tr in tracks.values() for v in tr.values()} == {traj.n_frames}
    np.testing.assert_allclose(pelvis["mink"]["position"], traj.root_pos, atol=2e-3)
    quat = pelvis["mink"]["quaternion"][:, [3, 0, 1, 2]]  # three.js x y z w -> w x y z
    assert np.abs(np.sum(quat * traj.root_quat, axis=1)).min() > 0.999
    travel = traj.root_pos[-1, :2] - traj.root_pos[0, :2]
    assert np.linalg.norm(travel) > 1.5, travel  # it walks: 3 s of an active walk
    forward = np.append(travel / np.linalg.norm(travel), 0.0)
    # side by side: each robot in its slot, across the direction of travel, the same offset all along
    slot = {n: _set_translation(cmds, f"{base}/robot_{n}") for n in ("mink", "mink_b")}
    slot["human"] = _set_translation(cmds, f"{base}/human")
    apart = slot["mink_b"] - slot["mink"]
    assert np.linalg.norm(apart) >= 1.0 and abs(apart @ forward) < 0.05 * np.linalg.norm(apart) and apart[2] == 0
    np.testing.assert_allclose(pelvis["mink_b"]["position"], pelvis["mink"]["position"], atol=1e-2)
    # the label follows the robot
    label = tracks[f"{base}/robot_mink/label"]["position"]
    np.testing.assert_allclose(label[:, :2], traj.root_pos[:, :2], atol=1e-6)
    # the human walks alongside at the robot's scale: it travels as far, never ahead or behind by
    # much, and stands on the floor at the robot's size
    bones = np.stack([v["position"] for p, v in tracks.items() if p.startswith(f"{base}/human/bones/")], axis=1)
    centre = bones.mean(axis=1)
    ahead = (centre - traj.root_pos) @ forward
    assert np.abs(ahead - ahead[0]).max() < 0.3 and abs(ahead[0]) < 0.3, ahead
    assert 0.85 < np.linalg.norm(centre[-1, :2] - centre[0, :2]) / np.linalg.norm(travel) < 1.15
    beside = slot["human"] - slot["mink"]
    assert np.linalg.norm(beside) >= 1.0 and abs(beside @ forward) < 0.05 * np.linalg.norm(beside)
    assert -0.02 < bones[0, :, 2].min() < 0.08  # its toes on the floor
    assert 0.9 < bones[..., 2].max() < 1.45     # the G1's size (1.30 m), not the 1.7 m actor's
    # a floor grid at z = 0 under the whole walk, and the root paths traced on it
    grid = _points(cmds, f"{base}/floor/grid")
    assert np.all(grid[:, 2] == 0)
    for n in ("mink", "mink_b"):
        on_floor = traj.root_pos[:, :2] + slot[n][:2]
        assert (grid[:, :2].min(axis=0) < on_floor.min(axis=0)).all()
        assert (grid[:, :2].max(axis=0) > on_floor.max(axis=0)).all()
        root_trace = _points(cmds, f"{base}/robot_{n}/traces/root")
        assert np.linalg.norm(root_trace[-1, :2] - root_trace[0, :2]) > 1.5
    assert f"{base}/robot_mink/traces/target_root" in {c["path"] for c in cmds if c["type"] == "set_object"}
    info = json.loads(re.search(r"var retargetkit = (\{.*?\});", (walk / "walk.html").read_text()).group(1))
    assert info["walking"] is True and info["root_travel_m"]["mink"] == pytest.approx(np.linalg.norm(travel), abs=0.01)


#: a robot's pelvis in the page's world, in robot axes (three.js is y-up: meshcat's scene turns z up)
PELVIS_JS = ("(() => {{ const o = viewer.scene_tree.children.meshcat.children.retargetkit.children"
             ".robot_{name}.children.bodies.children.pelvis.object;"
             " const v = o.getWorldPosition(o.position.clone()); return [v.x, -v.z, v.y]; }})()")


@needs_chromium
def test_the_walking_robots_move_in_chromium(walk):
    from retargetkit.formats.runfolder import read_joints_csv

    traj = read_joints_csv(walk / "run" / "mink" / "joints.csv")
    with Chromium((walk / "walk.html").as_uri()) as b:
        assert b.wait_for("typeof retargetkit !== 'undefined' && retargetkit.ready === true")
        fig = b.wait_for(FIGURES_JS)
        assert sorted(fig["names"]) == ["floor", "human", "robot_mink", "robot_mink_b"]
        assert fig["meshes"]["robot_mink"] == fig["meshes"]["robot_mink_b"] > 20
        at, img = {}, {}
        for t in (0.0, 2.5):
            b.js(f"viewer.animator.pause(); viewer.animator.seek({t}); true")
            time.sleep(0.4)
            at[t] = {n: np.array(b.js(PELVIS_JS.format(name=n))) for n in ("mink", "mink_b")}
            img[t] = b.screenshot(f"walk_t{t}")
        f = int(round(2.5 * 30))
        want = traj.root_pos[f] - traj.root_pos[0]
        for n in ("mink", "mink_b"):  # in the page's world: along the root path
            np.testing.assert_allclose(at[2.5][n] - at[0.0][n], want, atol=5e-3)
        apart = [at[t]["mink_b"] - at[t]["mink"] for t in at]
        np.testing.assert_allclose(apart[0], apart[1], atol=0.02)
        assert np.linalg.norm(apart[0]) >= 1.0
    for t, im in img.items():
        assert im.mean(axis=2).std() > 15, f"blank-looking canvas at t = {t}"
        assert hue_masks(im)["cyan"].sum() > 100, f"no human at t = {t}"
    changed = (np.abs(img[2.5].astype(int) - img[0.0].astype(int)).max(axis=2) > 30).mean()
    assert changed > 0.005, f"only {changed:.2%} of the pixels changed while walking"


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs Linux /proc")
@needs_chromium
def test_the_live_viewer_walks_too(walk):
    """The served scene is the static page's: the G1's pelvis in the page follows the root path."""
    from retargetkit.formats.runfolder import read_joints_csv

    traj = read_joints_csv(walk / "run" / "mink" / "joints.csv")
    live = LiveCompare(pipeline=walk / "walk.yaml", options=["--set", "retargeters=[{type: mink}]"])
    try:
        with Chromium(live.url) as b:
            b.wait_for(f"(() => {{ const f = {FIGURES_JS}; return f && f.names.length >= 3 && "
                       "f.meshes.robot_mink > 20 ? f : null; })()", timeout=60)
            b.wait_for("viewer.animator.actions.length > 20")
            at = {}
            for t in (0.0, 2.5):
                b.js(f"viewer.animator.pause(); viewer.animator.seek({t}); true")
                time.sleep(0.5)
                at[t] = np.array(b.js(PELVIS_JS.format(name="mink")))
            np.testing.assert_allclose(at[2.5] - at[0.0], traj.root_pos[75] - traj.root_pos[0], atol=5e-3)
    finally:
        rc = live.stop(signal.SIGINT)
    assert rc == 0, live.proc.stderr.read()
    assert gone(live.server_pid)


def test_report_shows_the_whole_body_metrics(walk, tmp_path):
    out = tmp_path / "report"
    r = cli("report", str(walk / "run"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    text = (out / "index.html").read_text()
    page = _Page()
    page.feed(text)
    assert page.tables == ["summary", "whole-body", "metrics-mink", "whole-body-mink", "metrics-mink_b",
                           "whole-body-mink_b"]
    assert "robot <b>g1</b>" in text
    m = json.loads((walk / "run" / "mink" / "metrics.json").read_text())["whole_body"]
    for col in ("foot sliding", "floating", "penetration", "max depth", "root error mean", "root travel / target",
                "left foot error", "right foot error"):
        assert col in text, col
    md = (out / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| mink |") and "%" in line)
    assert f"{100 * m['foot_sliding_share']:.1f} %" in row and f"{100 * m['floating_share']:.1f} %" in row
    assert f"{m['root_travel_m']:.2f} / {m['root_target_travel_m']:.2f}" in row
    assert f"{100 * m['root_error_m']['mean']:.1f} / " in row
    assert f"{m['foot_error_cm']['left_foot']['mean']:.1f} / " in row
    for side in ("left", "right"):
        assert f"contact frames {m['feet'][side]['contact_frames']}" in md
    assert "## Whole body" in md and "### Whole body" in md
    assert "plot-root" in page.images and (out / "root_path.png").is_file()
    assert md.count("(root_path.png)") == 1


def test_report_root_plot_takes_a_root_target_and_fixed_runs_have_none(walk, tmp_path):
    from retargetkit.evaluation.report import find_robot, load_run
    from retargetkit.evaluation.report.plots import plot_root, root_target
    from retargetkit.formats.runfolder import read_joints_csv, read_positions_csv, write_joints_csv, write_positions_csv
    from retargetkit.robots.bundle import get_robot
    from retargetkit.trajectory import JointTrajectory

    run = tmp_path / "run"
    shutil.copytree(walk / "run" / "mink", run / "mink")
    tg = read_positions_csv(run / "mink" / "targets.csv")
    root = read_joints_csv(run / "mink" / "joints.csv").root_pos
    write_positions_csv(run / "mink" / "targets.csv", tg.times, tg.names + ["pelvis"],
                        np.concatenate([tg.values, root[:, None]], axis=1))
    entries = load_run(run)
    g1 = get_robot("g1")
    assert find_robot(entries[0].joint_names, floating=True).name == "g1"
    assert find_robot(list(get_robot("g1_upper").joint_names)).name == "g1_upper"  # not the whole G1 that has them too
    assert root_target(entries, g1)[0] == "pelvis"
    assert plot_root(entries, g1, tmp_path / "root.png")
    fixed = read_joints_csv(run / "mink" / "joints.csv")  # the same joints without the root columns
    write_joints_csv(run / "mink" / "joints.csv", JointTrajectory(fixed.joint_names, fixed.times, fixed.q))
    (entry,) = load_run(run)
    assert entry.root_pos is None and not plot_root([entry], g1, tmp_path / "none.png")
