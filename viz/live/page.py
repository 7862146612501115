"""The live viewer's page: meshcat's viewer, connected to its server, following the robot.

The page is served by the viewer's own server (:mod:`viz.live.server`) at ``/harpy/``, beside
meshcat's page at ``/static/``. Its script keeps the orbit controls' target on the robot:
the centre of three.js's box of ``/meshcat/robot`` each frame, eased over
:data:`FOLLOW_EASE_S`, with the camera moved by the same step, so a user's orbit and zoom
are kept. What the run's sender sets on ``/harpy/camera`` configures it (properties
``harpy_offset`` and ``harpy_course``: camera minus target of each view, and the course
view's target, all in three.js's world frame, i.e. meshcat's ``rotated`` frame); the
sender's ``harpy_time`` on ``/harpy/clock`` is the simulated time shown (a replay's
animation time otherwise). A button (or the key ``c``) switches to the whole course.
"""

from __future__ import annotations

import html

from viz.replay.html_export import PAGE_TOP

__all__ = ["CAMERA_NODE", "CLOCK_NODE", "FOLLOW_EASE_S", "live_page_html"]

CAMERA_NODE = "/harpy/camera"
CLOCK_NODE = "/harpy/clock"
FOLLOW_EASE_S = 0.25
"""Time constant of the following target [s]."""

_PAGE = (
    PAGE_TOP
    + """    <script>
      var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
      try {{
        viewer.connect();  // the server that served the page
      }} catch (e) {{
        console.info("not connected to the meshcat server: ", e);
      }}
      var harpy = (function (ease) {{
        var THREE = MeshCat.THREE;
        var label = document.getElementById("harpy-info");
        var button = document.getElementById("harpy-view");
        var state = {{follow: true, offsets: {{}}, placed: false, last: performance.now()}};
        function prop(path, name) {{
          var node = viewer.scene_tree.find(path.split("/").filter(Boolean)).object;
          return node[name];
        }}
        function robotCenter() {{
          var robot = viewer.scene_tree.find(["meshcat", "robot"]).object;
          var box = new THREE.Box3().setFromObject(robot);
          return box.isEmpty() ? null : box.getCenter(new THREE.Vector3());
        }}
        function place(p, w) {{
          var c = viewer.controls.target, cam = viewer.camera.position;
          var d = new THREE.Vector3().subVectors(p, c).multiplyScalar(w);
          if (d.lengthSq() === 0) return;
          c.add(d);
          cam.add(d);
          viewer.set_dirty();
        }}
        function update() {{
          var now = performance.now(), dt = (now - state.last) / 1000;
          state.last = now;
          var offset = prop("{camera}", "harpy_offset");
          var course = prop("{camera}", "harpy_course");
          if (offset && !state.offsets.follow) {{
            state.offsets.follow = offset;
            var o = new THREE.Vector3().fromArray(offset);
            viewer.camera.position.copy(viewer.controls.target).add(o);
          }}
          if (state.follow) {{
            var p = robotCenter();
            if (p) {{
              place(p, state.placed ? Math.min(1, dt / ease) : 1);
              state.placed = true;
            }}
          }} else if (course) {{
            place(new THREE.Vector3().fromArray(course.target), 1);
          }}
          var t = prop("{clock}", "harpy_time");
          if ((t === undefined || t === null) && viewer.animator.duration > 0) {{
            t = viewer.animator.time;
          }}
          if (t !== undefined && t !== null) {{
            label.textContent = "{title} | t = " + t.toFixed(2) + " s";
          }}
        }}
        function setView(follow) {{
          var c = viewer.controls.target, cam = viewer.camera.position;
          var course = prop("{camera}", "harpy_course");
          state.offsets[state.follow ? "follow" : "course"] = cam.clone().sub(c).toArray();
          state.follow = !!follow;
          var o = state.offsets[state.follow ? "follow" : "course"] ||
            (course ? course.offset : null);
          state.placed = false;
          update();
          if (o) cam.copy(c).add(new THREE.Vector3().fromArray(o));
          button.textContent = state.follow ? "view: following the robot" : "view: whole course";
          viewer.set_dirty();
        }}
        var base = viewer.animator.update.bind(viewer.animator);
        viewer.animator.update = function () {{ base(); update(); }};
        button.onclick = function () {{ setView(!state.follow); }};
        document.addEventListener("keydown", function (e) {{
          if (e.key === "c" && e.target === document.body) setView(!state.follow);
        }});
        return {{update: update, setView: setView, state: state}};
      }})({ease});
    </script>
  </body>
</html>
"""
)


def live_page_html(viewer_js: str, title: str = "harpy live") -> str:
    """The page (see the module docstring), with meshcat's viewer script inlined."""
    return _PAGE.format(
        title=html.escape(title),
        info=f"{html.escape(title)}: waiting for the run",
        viewer_js=viewer_js,
        camera=CAMERA_NODE,
        clock=CLOCK_NODE,
        ease=FOLLOW_EASE_S,
    )
