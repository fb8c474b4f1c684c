"""Style rules the dashboard adds to viser's page.

viser 1.1.1 gives the number box beside each slider a width of 3rem (``Slider.tsx``), about
44 px: a value such as the Crazyflie's inertia, 0.0000166 kg m², needs 56 px and showed as
"0.00001". :data:`STYLE` widens those boxes (found by that inline width) to 4.6rem, enough for
ten characters; the slider beside it gives up the difference. :func:`install` adds it to every
page of a server, tabs that connect later included (a ``RunJavascriptMessage`` is kept for them).
"""

from __future__ import annotations

import json
import logging

log = logging.getLogger("nrotor-lab")

STYLE = """
.mantine-NumberInput-root[style*="width: 3rem"] { width: 4.6rem !important; }
"""

_SCRIPT = """(() => {
  if (document.getElementById("nrotor-lab-style")) return;
  const el = document.createElement("style");
  el.id = "nrotor-lab-style";
  el.textContent = %s;
  document.head.appendChild(el);
})();"""


def install(gui) -> bool:
    """Add :data:`STYLE` to every page of ``gui``'s server; False (logged) where this viser cannot."""
    if getattr(gui, "_nrotor_page_style", False):
        return True
    try:
        from viser._messages import RunJavascriptMessage

        gui._websock_interface.queue_message(RunJavascriptMessage(source=_SCRIPT % json.dumps(STYLE)))
    except (ImportError, AttributeError):
        log.warning("this viser cannot run a script in the page: slider number boxes keep their width")
        return False
    gui._nrotor_page_style = True
    return True
