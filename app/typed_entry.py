"""Typed numbers apply explicitly: on Enter or on leaving the box, never at each keystroke.

viser 1.1.1's client sends a number box's value at every change of its text: its
``NumberInput`` (``viser/client/src/components/NumberInput.tsx``) and the box beside each
slider (``Slider.tsx``) call ``setValue`` from Mantine's ``onChange``, which fires per key
(``finiteNumberOrNull`` only drops text that is not a number yet, such as ``"-"``). Typing
25 therefore flew 2 first. viser's forms (``add_form``) commit on Enter but not on leaving
a box, and leave the per-key updates as they are; the server cannot tell a key in a
slider's box from a drag of the slider.

So the page holds the text back instead: :data:`SCRIPT`, run once in every page
(:func:`install`, viser's ``RunJavascriptMessage``, kept for tabs that connect later),
listens in the capture phase on ``window``, ahead of React's listeners on its root:

* an ``input`` event of a Mantine number box (``input.mantine-NumberInput-input``) is
  stopped before React sees it, so the box shows the typed text and nothing is sent;
* Enter, the native ``change`` (the box loses focus after an edit) and ``focusout``
  re-dispatch one ``input`` event that React does see: Mantine's ``onChange`` runs once
  with the whole number and viser sends that one value.

Slider drags, the step arrows and arrow keys change the value through Mantine's own
handlers, not through ``input`` events: they stay continuous (the server coalesces them,
:mod:`app.state`).
"""

from __future__ import annotations

import logging

log = logging.getLogger("nrotor-lab")

#: the boxes whose typing is held back until Enter or leaving them
SELECTOR = "input.mantine-NumberInput-input"

SCRIPT = """
(() => {
  if (window.__nrotorTypedEntry) return;
  window.__nrotorTypedEntry = { commits: 0 };
  const SELECTOR = "__SELECTOR__";
  let passing = false;
  const box = (el) => el instanceof HTMLInputElement && el.matches(SELECTOR);
  const commit = (el) => {
    if (!el.__nrotorPending) return;
    el.__nrotorPending = false;
    passing = true;
    try {
      el.dispatchEvent(new Event("input", { bubbles: true }));
    } finally {
      passing = false;
    }
    window.__nrotorTypedEntry.commits += 1;
  };
  window.addEventListener("input", (e) => {
    if (passing || !box(e.target)) return;
    e.target.__nrotorPending = true;
    e.stopImmediatePropagation();
  }, true);
  window.addEventListener("keydown", (e) => {
    if (box(e.target) && e.key === "Enter") commit(e.target);
  }, true);
  window.addEventListener("change", (e) => { if (box(e.target)) commit(e.target); }, true);
  window.addEventListener("focusout", (e) => { if (box(e.target)) commit(e.target); }, true);
})();
""".replace("__SELECTOR__", SELECTOR)


def install(gui) -> bool:
    """Run :data:`SCRIPT` in every page of ``gui``'s server (or tab, for a ``client.gui``),
    those connecting later included; False (logged) where this viser cannot."""
    if getattr(gui, "_nrotor_typed_entry", False):
        return True
    try:
        from viser._messages import RunJavascriptMessage

        gui._websock_interface.queue_message(RunJavascriptMessage(source=SCRIPT))
    except (ImportError, AttributeError):
        log.warning("this viser cannot run a script in the page: number boxes apply at each keystroke")
        return False
    gui._nrotor_typed_entry = True
    return True
