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

Keys on these boxes are kept from React too: react-number-format (Mantine's NumberInput)
notes the caret at each ``keydown`` and reads the next ``input`` event as that one key's
edit, so "7.25" typed over "12" was read as one character inserted into "12" and refused;
with no keydown seen it compares the whole old text with the new one. (The arrow keys no
longer step a box's value; the slider beside it still takes them.) Slider drags and the
step buttons change the value through Mantine's own handlers, not through ``input``
events: they stay continuous (the server coalesces them, :mod:`app.state`).

What is typed still reaches the server as a *candidate*, never applied: the Tuning tab's
ghost response flies it before Enter (issue 13). Each held key writes
``{"uuid": <the box's component>, "text": <its text>, "n": <count>}`` into one text input
of viser's (:data:`CHANNEL_LABEL`, its row hidden by the script once it is there), whose
update the server hands to ``on_typed(uuid, text)`` (:func:`install`) instead of applying it.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable

log = logging.getLogger("nrotor-lab")

#: the boxes whose typing is held back until Enter or leaving them
SELECTOR = "input.mantine-NumberInput-input"
#: the text input that carries typed candidates to the server (hidden in the page)
CHANNEL_LABEL = "typed candidate (-)"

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
  const CHANNEL = "__CHANNEL__";
  const hide = () => {  // the channel's row (its component's outer box); no CSS :has(), costly to restyle
    const label = CHANNEL && document.querySelector(`label[for="${CHANNEL}"]`);
    const row = label && label.closest(".mantine-Flex-root")?.parentElement;
    if (row && row.style.display !== "none") row.style.display = "none";
    return Boolean(row);
  };
  if (CHANNEL) {
    const timer = setInterval(() => { if (hide()) clearInterval(timer); }, 200);
  }
  let sent = 0;
  const candidate = (el) => {  // tell the server what is typed, through the channel's text input
    const label = CHANNEL && document.querySelector(`label[for="${CHANNEL}"]`);
    let row = el.parentElement, owner = null;
    while (row && !(owner = row.querySelector("label[for]"))) row = row.parentElement;
    if (!label || !owner) return;
    const input = label.closest(".mantine-Flex-root")?.querySelector("input");
    if (!input) return;
    hide();
    sent += 1;
    const text = JSON.stringify({ uuid: owner.getAttribute("for"), text: el.value, n: sent });
    Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set.call(input, text);
    input.dispatchEvent(new Event("input", { bubbles: true }));
  };
  window.addEventListener("input", (e) => {
    if (passing || !box(e.target)) return;
    e.target.__nrotorPending = true;
    e.stopImmediatePropagation();
    candidate(e.target);
  }, true);
  window.addEventListener("keydown", (e) => {
    if (!box(e.target)) return;
    if (e.key === "Enter") commit(e.target);
    // React sees no key of these boxes: react-number-format notes the caret at each keydown and
    // reads the next input event as that one key's edit (a whole number typed since would be
    // misread); the keys still type, as the browser's own default action
    e.stopImmediatePropagation();
  }, true);
  window.addEventListener("change", (e) => { if (box(e.target)) commit(e.target); }, true);
  window.addEventListener("focusout", (e) => { if (box(e.target)) commit(e.target); }, true);
})();
"""


def script(channel_uuid: str = "") -> str:
    """:data:`SCRIPT` for a server whose candidate channel is the text input ``channel_uuid``."""
    return SCRIPT.replace("__SELECTOR__", SELECTOR).replace("__CHANNEL__", channel_uuid)


def parse_candidate(text: str) -> tuple[str, float] | None:
    """``(component uuid, number)`` of a channel message, or None (not a number yet: "-", "1e")."""
    try:
        msg = json.loads(text)
        value = float(msg["text"])
    except (ValueError, TypeError, KeyError):
        return None
    return (str(msg.get("uuid", "")), value) if math.isfinite(value) else None


def install(gui, on_typed: Callable[[str, float], None] | None = None) -> bool:
    """Run the script in every page of ``gui``'s server (or tab, for a ``client.gui``), those
    connecting later included; with ``on_typed``, a candidate channel (a text input added where
    ``gui`` adds now, hidden in the page) whose messages call ``on_typed(uuid, value)`` with the
    uuid of the box's component (a slider's or a number's). False (logged) where this viser cannot."""
    if getattr(gui, "_nrotor_typed_entry", False):
        return True
    try:
        from viser._messages import RunJavascriptMessage

        channel = ""
        if on_typed is not None:
            handle = gui.add_text(CHANNEL_LABEL, "", hint="carries typed numbers to the ghost response")

            async def _candidate(event) -> None:  # async: in the order the page sent them
                if event.client is None:
                    return
                got = parse_candidate(handle.value)
                if got is not None:
                    on_typed(*got)

            handle.on_update(_candidate)
            channel = handle._impl.uuid
        gui._websock_interface.queue_message(RunJavascriptMessage(source=script(channel)))
    except (ImportError, AttributeError):
        log.warning("this viser cannot run a script in the page: number boxes apply at each keystroke")
        return False
    gui._nrotor_typed_entry = True
    return True
