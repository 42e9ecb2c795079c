"""The page's layout, switched by the user: "Analysis" (wide plots, the 3-D view paused) or "3-D" (issue 19).

The placeholder for the layout control; see :class:`LayoutView`.
"""

from __future__ import annotations

HIDE_3D_STYLE = "div:has(> div > div > canvas[data-engine]) {display: none !important;}"
"""CSS that takes viser's 3-D view out of the page: the div that viser's ``ViewerCanvas`` watches with an
IntersectionObserver (``client/src/App.tsx``: ``useInView`` on the wrapper of react-three-fiber's canvas, which
three.js marks ``data-engine``). Not laid out, it is out of view, so viser mounts ``DisableRender`` and renders no
frame (neither the 1 s heartbeat nor the 250 ms after each scene change) and the page reads no WebGL frame back."""
