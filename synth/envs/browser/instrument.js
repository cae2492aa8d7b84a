// BrowserEnv instrumentation, injected into every frame before the page's own scripts.
//
// It replaces the original BrowserEnv's browser extension. Two channels reach Python:
//   * window.__synthEmit(event): pushed the moment it happens (clicks, submits), so an event
//     is not lost when the click navigates away from the document that saw it;
//   * window.__synth.drain(): pulled once per step, returns the state accumulated since the
//     previous drain (scroll delta, selection, hovered link, links on a fresh page).
(() => {
  if (window.__synth || window.top !== window) return;
  const MAX_TEXT = 200;
  const state = {
    lastX: window.scrollX,
    lastY: window.scrollY,
    hover: null,
    linksSent: false,
    lastSelection: "",
    navigating: false,
  };

  const clean = (s) => (s || "").replace(/\s+/g, " ").trim().slice(0, MAX_TEXT);
  const rectOf = (el) => {
    const r = el.getBoundingClientRect();
    return [Math.round(r.x), Math.round(r.y), Math.round(r.width), Math.round(r.height)];
  };
  const textOf = (el) =>
    clean(el.innerText || el.value || el.getAttribute("aria-label") || el.title || el.alt || "");
  const emit = (ev) => {
    try {
      if (window.__synthEmit) window.__synthEmit(ev);
    } catch (e) {
      /* binding missing (e.g. about:blank): nothing to report to */
    }
  };
  const INTERESTING = "a[href], button, input, select, option, textarea, label, summary, [onclick]";

  document.addEventListener(
    "click",
    (e) => {
      const raw = e.target instanceof Element ? e.target : e.target.parentElement;
      if (!raw) return;
      const el = raw.closest(INTERESTING) || raw;
      const link = raw.closest("a[href]");
      if (link && !e.defaultPrevented) state.navigating = true;
      emit({
        type: "click",
        text: textOf(el),
        tag: el.tagName.toLowerCase(),
        rect: rectOf(el),
        href: link ? link.href : null,
        x: e.clientX,
        y: e.clientY,
      });
    },
    true
  );
  document.addEventListener("submit", (e) => {
    state.navigating = true;
    emit({ type: "submit", action: e.target.action || location.href });
  }, true);
  window.addEventListener("beforeunload", () => { state.navigating = true; });
  document.addEventListener(
    "mouseover",
    (e) => {
      const t = e.target instanceof Element ? e.target.closest("a[href]") : null;
      const href = t ? t.href : null;
      if (href !== (state.hover && state.hover.href)) {
        // Pushed: a plain cursor nudge is not followed by a drain.
        emit({ type: "hover", href: href || "", text: t ? textOf(t) : "" });
      }
      state.hover = t ? { href: t.href, text: textOf(t), rect: rectOf(t) } : null;
    },
    true
  );

  // Block-level element holding a node: sentences are cut within one paragraph.
  const blockOf = (node) => {
    let el = node.nodeType === 1 ? node : node.parentElement;
    while (el && el !== document.body && getComputedStyle(el).display.startsWith("inline")) {
      el = el.parentElement;
    }
    return el || document.body;
  };
  const SENTENCE = /[^.!?]+(?:[.!?]+["'\u201d)\]]*|$)/g;

  // The selection as whole sentences: every sentence of the block it overlaps, with the
  // fraction of that sentence's characters that are selected.
  const selectionSentences = () => {
    const sel = window.getSelection();
    if (!sel || sel.rangeCount === 0 || sel.isCollapsed) return { text: "", sentences: [] };
    const range = sel.getRangeAt(0);
    const text = range.toString();
    if (!text.trim()) return { text: "", sentences: [] };
    const block = blockOf(range.commonAncestorContainer);
    const pre = document.createRange();
    pre.selectNodeContents(block);
    try {
      pre.setEnd(range.startContainer, range.startOffset);
    } catch (e) {
      return { text: clean(text), sentences: [] };
    }
    const start = pre.toString().length;
    const end = start + text.length;
    const all = block.textContent;
    const out = [];
    let m;
    SENTENCE.lastIndex = 0;
    while ((m = SENTENCE.exec(all)) !== null) {
      if (m[0].length === 0) { SENTENCE.lastIndex++; continue; }
      const s = m.index;
      const e = s + m[0].length;
      if (e > start && s < end) {
        const lead = m[0].length - m[0].trimStart().length;
        const body = m[0].trim();
        if (!body) continue;
        const bs = s + lead;
        const be = bs + body.length;
        const covered = Math.max(0, Math.min(be, end) - Math.max(bs, start)) / body.length;
        out.push({ text: body.replace(/\s+/g, " "), covered: Math.round(covered * 1000) / 1000 });
      }
    }
    return { text: text.replace(/\s+/g, " ").trim().slice(0, 2000), sentences: out };
  };

  const links = () => {
    const out = [];
    for (const a of document.querySelectorAll("a[href]")) {
      if (out.length >= 200) break;
      out.push({ href: a.href, text: textOf(a) });
    }
    return out;
  };

  window.__synth = {
    // Like drain(), after two animation frames: a wheel scroll lands asynchronously.
    drainAfterFrames() {
      return new Promise((resolve) => {
        const done = () => resolve(window.__synth.drain());  // drain() never throws
        const timer = setTimeout(done, 200);  // hidden pages get no frames
        requestAnimationFrame(() => requestAnimationFrame(() => { clearTimeout(timer); done(); }));
      });
    },
    // Called by Python once per step. A document half-replaced by a navigation can make the
    // reads below throw; that is reported as a lost drain, not as a browser failure.
    drain() {
      try {
        return this._drain();
      } catch (e) {
        return { lost: true, navigating: true, error: String(e) };
      }
    },
    _drain() {
      const x = window.scrollX, y = window.scrollY;
      const out = {
        url: location.href,
        ready: document.readyState,
        scroll: [x, y],
        scrollDelta: [x - state.lastX, y - state.lastY],
        // documentElement is null for a moment while a new document replaces the old one.
        docHeight: document.documentElement ? document.documentElement.scrollHeight : 0,
        hover: state.hover,
        navigating: state.navigating,
        selection: null,
        links: null,
        focus: null,
        // A page that keeps its own state (a MiniWoB++ task's reward) exposes it here.
        page: typeof window.__synthPageState === "function" ? window.__synthPageState() : null,
      };
      state.lastX = x;
      state.lastY = y;
      state.navigating = false;
      const sel = selectionSentences();
      if (sel.text !== state.lastSelection) {
        state.lastSelection = sel.text;
        out.selection = sel;
      }
      if (!state.linksSent && document.readyState !== "loading") {
        state.linksSent = true;
        out.links = links();
      }
      const f = document.activeElement;  // null while a document is being replaced
      if (f && f !== document.body) out.focus = { tag: f.tagName.toLowerCase(), name: f.name || "" };
      return out;
    },
    // Client rectangles (one per line box) of a text's first occurrence, viewport pixels.
    textRects(text, root) {
      const scope = (root && document.querySelector(root)) || document.body;
      const walker = document.createTreeWalker(scope, NodeFilter.SHOW_TEXT);
      let n;
      while ((n = walker.nextNode())) {
        const i = n.textContent.indexOf(text);
        if (i >= 0) {
          const r = document.createRange();
          r.setStart(n, i);
          r.setEnd(n, i + text.length);
          return Array.from(r.getClientRects()).filter((b) => b.width > 0)
            .map((b) => [b.x, b.y, b.width, b.height]);
        }
      }
      return null;
    },
    // Bounding rectangle (viewport pixels) of the first element matching a CSS selector (with
    // text content `text` if both are given), or of the first occurrence of `text`; used by scripted agents and tests.
    rect(selector, text) {
      let el = null;
      if (selector && text) {
        for (const c of document.querySelectorAll(selector)) {
          if (c.textContent.replace(/\s+/g, " ").trim() === text) { el = c; break; }
        }
      } else if (selector) {
        el = document.querySelector(selector);
      } else if (text) {
        const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
        let n;
        while ((n = walker.nextNode())) {
          const i = n.textContent.indexOf(text);
          if (i >= 0) {
            const r = document.createRange();
            r.setStart(n, i);
            r.setEnd(n, i + text.length);
            const b = r.getBoundingClientRect();
            return [b.x, b.y, b.width, b.height];
          }
        }
      }
      if (!el) return null;
      const b = el.getBoundingClientRect();
      return [b.x, b.y, b.width, b.height];
    },
  };
})();
