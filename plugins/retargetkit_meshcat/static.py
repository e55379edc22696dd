"""One self-contained, offline HTML file of a meshcat scene, without a server.

meshcat's own ``Visualizer.static_html()`` asks the running server for its
scene tree and does embed the viewer JavaScript (``main.min.js``) and the
animation, but (0.3.2) it needs a live server, emits the root node's
animation *before* the objects it animates, and applies every command
through an independent ``fetch(data:...)`` promise, so the order in which
they land is up to the browser. :class:`RecordingWindow` stands in for the
server connection (``Visualizer(window=RecordingWindow())``), keeps the same
scene tree the server would (later commands on a path replace earlier
ones), and :func:`static_html` replays it synchronously, in order: objects,
properties and transforms first, the animation last.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import umsgpack

from meshcat.servers.tree import SceneTree, find_node, walk

VIEWER_JS = Path(__import__("meshcat").__file__).parent / "viewer" / "dist" / "main.min.js"


class RecordingWindow:
    """A meshcat ``ViewerWindow`` look-alike that records commands instead of sending them."""

    web_url = ""

    def __init__(self):
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command) -> None:
        data = command.lower()
        # single-precision floats: a third smaller, and what three.js keeps anyway (Float32Array)
        packed = umsgpack.packb(data, force_float_precision="single")
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        if kind == "set_animation":
            self.animation = packed
            return
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)

    def commands(self) -> list[bytes]:
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    def close(self) -> None:  # Visualizer.close() calls window.close()
        pass


PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#retargetkit-caption {{ position: absolute; left: 10px; bottom: 10px; font: 14px sans-serif; color: #222;
  background: rgba(255,255,255,0.75); padding: 4px 8px; border-radius: 4px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="retargetkit-caption">{caption}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var retargetkit = {info};
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var bin = atob(commands[i]);
    var bytes = new Uint8Array(bin.length);
    for (var k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);
  }}
  retargetkit.ready = true;
}})();
</script>
</body>
</html>
"""


def static_html(window: RecordingWindow, title: str = "retargetkit compare", caption: str = "",
                info: dict | None = None) -> str:
    """The recorded scene as one HTML page: viewer JavaScript, every command and the animation inline."""
    import html

    commands = [base64.b64encode(c).decode("ascii") for c in window.commands()]
    return PAGE.format(
        title=html.escape(title), caption=html.escape(caption),
        viewer_js=VIEWER_JS.read_text(encoding="utf-8"),
        info=json.dumps(info or {}).replace("</", "<\\/"),
        commands=json.dumps(commands),
    )
