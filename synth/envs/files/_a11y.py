"""Read the file manager's state from its accessibility tree (AT-SPI), as a helper process.

Run by :mod:`synth.envs.files.manager` with Debian's Python (``/usr/bin/python3``), which has
``pyatspi`` from ``python3-pyatspi``; synth's own environment does not need it. One helper per
instance, on the instance's private session bus (``DBUS_SESSION_BUS_ADDRESS``). It reads one
JSON command per line on stdin and answers one JSON line on stdout:

* ``{"cmd": "view"}``: ``{"ok": true, "folder": "/home/user/docs", "items": [{"name": ...,
  "rect": [x, y, w, h], "selected": bool}, ...], "windows": [{"role": ..., "title": ...}],
  "focus": "..."}``; ``{"ok": false, "error": "..."}`` when the file manager is not there.

Standard library plus pyatspi only; the instance folder is on its command line so the
instance's watchdog finds and kills it with the rest.
"""

import json
import sys

APP = "pcmanfm"


def _find(node, role, out, skip=("menu", "menu bar", "tool tip")):
    try:
        r = node.getRoleName()
    except Exception:
        return out
    if r in skip:
        return out
    if r == role:
        out.append(node)
    for i in range(node.childCount):
        child = node.getChildAtIndex(i)
        if child is not None:
            _find(child, role, out, skip)
    return out


class Reader:
    def __init__(self):
        import pyatspi
        from gi.repository import Atspi

        Atspi.set_timeout(1500, 3000)
        self.pyatspi = pyatspi
        self.app = None
        self.table = None
        self.pathbar = None

    def _app(self):
        desktop = self.pyatspi.Registry.getDesktop(0)
        for i in range(desktop.childCount):
            a = desktop.getChildAtIndex(i)
            if a is not None and a.name == APP:
                return a
        return None

    def _locate(self):
        self.app = self._app()
        if self.app is None:
            raise LookupError("the file manager is not on the accessibility bus")
        frames = [self.app.getChildAtIndex(i) for i in range(self.app.childCount)]
        main = next(f for f in frames if f is not None and f.getRoleName() == "frame")
        # The folder view is the table with column headers (the places pane has one column).
        tables = [t for t in _find(main, "table", []) if t.queryTable().nColumns > 1]
        if not tables:
            raise LookupError("no folder view (detailed list) in the file manager window")
        self.table = tables[0]
        buttons = _find(main, "radio button", [])
        self.pathbar = buttons[0].parent if buttons else None

    def _folder(self):
        if self.pathbar is None:
            return ""
        parts = []
        checked = self.pyatspi.STATE_CHECKED
        for i in range(self.pathbar.childCount):
            b = self.pathbar.getChildAtIndex(i)
            parts.append(b.name)
            if b.getState().contains(checked):
                break
        if not parts:
            return ""
        return "/" + "/".join(p for p in parts[1:])

    def _items(self):
        t = self.table.queryTable()
        sel_state = self.pyatspi.STATE_SELECTED
        items = []
        for r in range(t.nRows):
            cell = t.getAccessibleAt(r, 0)
            name_cell = cell.getChildAtIndex(1) if cell.childCount > 1 else cell
            e = cell.queryComponent().getExtents(0)
            # The cell's own state, not Table.getSelectedRows: the latter keeps the old
            # rows' selection for a moment after the view switches folders.
            items.append({"name": name_cell.name, "rect": [e.x, e.y, e.width, e.height],
                          "selected": bool(name_cell.getState().contains(sel_state))})
        return items

    def _windows(self):
        out = []
        for i in range(self.app.childCount):
            w = self.app.getChildAtIndex(i)
            if w is None:
                continue
            st = w.getState()
            if st.contains(self.pyatspi.STATE_SHOWING) or st.contains(self.pyatspi.STATE_VISIBLE):
                e = w.queryComponent().getExtents(0)
                out.append({"role": w.getRoleName(), "title": w.name,
                            "rect": [e.x, e.y, e.width, e.height]})
        return out

    def view(self):
        for attempt in range(2):
            try:
                if self.table is None or attempt:
                    self._locate()
                return {"ok": True, "folder": self._folder(), "items": self._items(),
                        "windows": self._windows()}
            except Exception as exc:
                self.table = None
                err = f"{type(exc).__name__}: {exc}"
        return {"ok": False, "error": err}


def main():
    reader = Reader()
    for line in sys.stdin:
        try:
            cmd = json.loads(line).get("cmd")
        except ValueError:
            cmd = None
        if cmd == "view":
            out = reader.view()
        elif cmd == "ping":
            out = {"ok": True}
        else:
            out = {"ok": False, "error": f"unknown command {line.strip()!r}"}
        sys.stdout.write(json.dumps(out) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
