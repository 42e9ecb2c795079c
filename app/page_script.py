"""The small page script the workbench adds to viser's client (viser 1.1.1), installed once per page.

It does two things viser's React client does not:

1. **Commit typed numbers** (:mod:`app.number_field`): leaving a box whose text changed submits its form, and
   Enter submits it once 80 ms have passed since the last keystroke (at once if they have; the browser's own
   Enter submission is held back). The wait matters: viser's client throttles its messages to one per 50 ms and
   keeps only the latest (``client/src/WebsocketUtils.ts``, ``makeThrottledMessageSender``), so a submit sent
   within 50 ms of the last keystroke would replace that keystroke's text on the way to the server; a person
   pressing Enter a moment after typing no longer waits (issue 19 item 2: the 80 ms were a quarter of the
   budget).
2. **Tie every label to its input** (issue 19 item 9): viser renders ``<label for=UUID>`` beside each control,
   but its text input (``TextInput.tsx``) and the number box beside a slider carry no ``id=UUID``, so the label
   names nothing (screen readers, Playwright's ``get_by_label``). The script gives such a label an id and the
   row's unlabelled inputs ``aria-labelledby`` it; React leaves attributes it does not manage alone.
3. **Report the open folders** (issue 19, plots only where visible): viser's folders tell the server nothing of
   open or closed. After each DOM change (one animation frame later) and 0 and 400 ms after each click (a closing
   folder hides its content when its 200 ms animation ends) the script lists the folders whose chevron points up
   and whose header is laid out (``offsetParent``: not in a closed folder or a hidden tab) and, when the list
   changed, types it as JSON into the text control :data:`app.open_folders.REPORT_LABEL`, whose row it hides.

viser renders HTML with ``innerHTML`` (``components/Html.tsx``), where a ``<script>`` does not run but an
image's ``onerror`` does, once, when the element is inserted. The text is the server's own, with no user input.
"""

from __future__ import annotations

import viser

from app.open_folders import REPORT_LABEL

_SCRIPT = """
if (!window.__washout) {
  window.__washout = 1;
  var lastInput = 0;
  var submitSoon = function (form) {
    var wait = Math.max(0, 80 - (performance.now() - lastInput));
    setTimeout(function () { if (form.isConnected) form.requestSubmit(); }, wait);
  };
  document.addEventListener('input', function (e) {
    var t = e.target;
    lastInput = performance.now();
    if (t && t.form) t.form.dataset.typed = '1';
  }, true);
  document.addEventListener('focusout', function (e) {
    var t = e.target;
    if (t && t.form && t.form.dataset.typed) { delete t.form.dataset.typed; submitSoon(t.form); }
  }, true);
  document.addEventListener('keydown', function (e) {
    var t = e.target;
    if (e.key === 'Enter' && t && t.tagName === 'INPUT' && t.form) {
      e.preventDefault(); delete t.form.dataset.typed; submitSoon(t.form);
    }
  }, true);
  var tie = function () {
    document.querySelectorAll('label[for]').forEach(function (label) {
      var row = label.closest('.mantine-Flex-root, [class*=Flex]') || label.parentElement.parentElement.parentElement;
      if (!row) return;
      if (!label.id) label.id = 'label-' + label.htmlFor;
      row.querySelectorAll('input:not([type=hidden]), textarea').forEach(function (input) {
        if (input.id !== label.htmlFor && !input.getAttribute('aria-labelledby'))
          input.setAttribute('aria-labelledby', label.id);
      });
    });
  };
  var reported = null;
  var report = function () {
    var box = null;
    document.querySelectorAll('label[for]').forEach(function (label) {
      if (label.textContent.trim() !== 'REPORT_LABEL') return;
      var row = label.closest('.mantine-Flex-root, [class*=Flex]') || label.parentElement.parentElement.parentElement;
      if (row.style.display !== 'none') row.style.display = 'none';
      box = row.querySelector('input');
    });
    if (!box) return;
    var open = [];
    document.querySelectorAll('svg.tabler-icon-chevron-up').forEach(function (icon) {
      var head = icon.parentElement;
      if (head && head.offsetParent !== null) open.push(head.textContent.trim());
    });
    var text = JSON.stringify(open.sort());
    if (text === reported) return;
    reported = text;
    Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set.call(box, text);
    box.dispatchEvent(new Event('input', {bubbles: true}));
  };
  document.addEventListener('click', function () { setTimeout(report, 0); setTimeout(report, 400); }, true);
  var pending = false;
  new MutationObserver(function () {
    if (pending) return;
    pending = true;
    requestAnimationFrame(function () { pending = false; tie(); report(); });
  }).observe(document.body, {childList: true, subtree: true});
  tie();
  report();
}
""".replace("REPORT_LABEL", REPORT_LABEL)


STYLE = ("<style>div:has(> .ww-verdict), div:has(> div > .ww-verdict) {position: sticky; top: 0; z-index: 3; "
         "background: var(--mantine-color-body, #fff); border-bottom: 1px solid #ddd; padding-bottom: 2px;}</style>")
"""The verdict line stays on top of the analysis panel while its plots scroll (issue 19 item 3)."""


def page_script_html() -> str:
    """The script as viser HTML (an image that fails to load runs it)."""
    code = " ".join(line.strip() for line in _SCRIPT.strip().splitlines())
    return STYLE + f'<img src="data:," alt="" style="display:none" onerror="{code.replace(chr(34), "&quot;")}">'


def install_page_script(gui: viser.GuiApi) -> viser.GuiHtmlHandle:
    """Add the script to the page (once, at the top of the control panel)."""
    return gui.add_html(page_script_html())
