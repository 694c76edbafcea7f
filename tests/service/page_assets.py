"""What a page makes a browser load: the URLs of its scripts, images, stylesheets and CSS."""

from __future__ import annotations

import re
from html.parser import HTMLParser

LOADING_ATTRIBUTES = {("script", "src"), ("img", "src"), ("link", "href"), ("iframe", "src"), ("source", "src"),
                      ("embed", "src"), ("object", "data"), ("video", "src"), ("audio", "src")}
CSS_URL = re.compile(r"""url\(\s*['"]?([^'")]+)['"]?\s*\)|@import\s+['"]([^'"]+)['"]""")


class _Loads(HTMLParser):
    """The URLs a page makes the browser load: script, img, link... sources, and CSS urls in style."""

    def __init__(self):
        super().__init__()
        self.urls: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if (tag, name) in LOADING_ATTRIBUTES and value:
                self.urls.append(value)
            if name == "style" and value:
                self.urls += css_urls(value)
        self._in_style = tag == "style"

    def handle_data(self, data):
        if self._in_style:
            self.urls += css_urls(data)


def css_urls(text: str) -> list[str]:
    return [url or imported for url, imported in CSS_URL.findall(text) if not (url or "").startswith("data:")]


def loaded_urls(html: str) -> list[str]:
    parser = _Loads()
    parser.feed(html)
    return parser.urls
