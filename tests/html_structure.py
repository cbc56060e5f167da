"""An HTML structure checker for the report's tests: nesting errors, ids, element counts,
attributes, the cell texts of every table (by id) and the page text."""

from __future__ import annotations

from html.parser import HTMLParser

VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}
SVG_VOID = {"path", "line", "rect", "circle", "polyline", "polygon", "stop", "use"}


class Structure(HTMLParser):
    """Collects nesting errors, ids, element counts, tables (cell texts) and attributes."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.ids: list[str] = []
        self.count: dict[str, int] = {}
        self.attrs: list[tuple[str, str, str]] = []
        self.tables: dict[str, list[list[str]]] = {}
        self._table: list[str] = []
        self._cells: list[list[str]] = []  # open td/th (nested tables nest cells)
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.count[tag] = self.count.get(tag, 0) + 1
        for k, v in attrs:
            self.attrs.append((tag, k, v or ""))
            if k == "id":
                self.ids.append(v)
        if tag == "table":
            tid = dict(attrs).get("id") or f"table{self.count['table']}"
            self._table.append(tid)
            self.tables[tid] = []
        elif tag == "tr" and self._table:
            self.tables[self._table[-1]].append([])
        elif tag in ("td", "th") and self._table:
            self._cells.append([])
        elif tag == "br" and self._cells:
            self._cells[-1].append(" ")
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.count[tag] = self.count.get(tag, 0) + 1
        for k, v in attrs:
            self.attrs.append((tag, k, v or ""))
        if tag not in VOID and tag not in SVG_VOID:
            self.errors.append(f"self-closing non-void <{tag}/>")

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
            return
        self.stack.pop()
        if tag in ("td", "th") and self._cells and self._table:
            text = " ".join("".join(self._cells.pop()).split())
            rows = self.tables[self._table[-1]]
            if rows:
                rows[-1].append(text)
            if self._cells:
                self._cells[-1].append(" " + text + " ")
        elif tag == "table":
            self._table.pop()

    def handle_data(self, data):
        self.text.append(data)
        if self._cells:
            self._cells[-1].append(data)


def parse(html_text: str) -> Structure:
    s = Structure()
    s.feed(html_text)
    s.close()
    return s
