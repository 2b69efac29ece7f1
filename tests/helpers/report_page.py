"""A report page parsed with the standard library's HTML parser: its elements, tables and
scripts, as a browser's parser sees them."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source",
         "track", "wbr"}


@dataclass
class Element:
    """One element: tag, attributes and the text inside it (children's included)."""

    tag: str
    attrs: dict[str, str]
    text: str = ""
    children: list[Element] = field(default_factory=list)


class _Parser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.root = Element("#root", {})
        self.stack = [self.root]
        self.elements: list[Element] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        element = Element(tag, {k: v or "" for k, v in attrs})
        self.stack[-1].children.append(element)
        self.elements.append(element)
        if tag not in _VOID:
            self.stack.append(element)

    def handle_endtag(self, tag: str) -> None:
        for i in range(len(self.stack) - 1, 0, -1):
            if self.stack[i].tag == tag:
                del self.stack[i:]
                return

    def handle_data(self, data: str) -> None:
        for element in self.stack:
            element.text += data


@dataclass
class Page:
    """A parsed report."""

    elements: list[Element]

    @classmethod
    def read(cls, path: Path) -> Page:
        return cls.parse(path.read_text(encoding="utf-8"))

    @classmethod
    def parse(cls, text: str) -> Page:
        parser = _Parser()
        parser.feed(text)
        parser.close()
        return cls(parser.elements)

    def by_id(self, element_id: str) -> Element | None:
        return next((e for e in self.elements if e.attrs.get("id") == element_id), None)

    def table(self, element_id: str) -> tuple[list[str], list[dict[str, str]]]:
        """The ``data-column`` header and rows (column -> cell text) of a table."""
        table = self.by_id(element_id)
        assert table is not None, f"no table #{element_id}"
        header: list[str] = []
        rows: list[dict[str, str]] = []
        for element in _walk(table):
            if element.tag == "th" and "data-column" in element.attrs:
                header.append(element.attrs["data-column"])
            if element.tag == "tr":
                cells = {c.attrs["data-column"]: c.text.strip() for c in element.children
                         if c.tag == "td" and "data-column" in c.attrs}
                if cells:
                    rows.append(cells)
        return header, rows

    def viewer_data(self) -> list[dict]:
        node = self.by_id("viewer-data")
        assert node is not None, "no viewer data"
        return json.loads(node.text)


def _walk(element: Element):
    yield element
    for child in element.children:
        yield from _walk(child)
