"""
Check the manual's internal links (`make docs`), without the network.

Every relative href and src of the built HTML must name a file that exists and, with a
``#fragment``, an id in it; links to other sites are left alone.

Usage: python docs/check_links.py docs/_build/html
"""
from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path
import sys
from urllib.parse import unquote, urlsplit


class _Page(HTMLParser):
    """The ids and the relative links of one HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for key, value in attrs:
            if key in ('id', 'name') and value:
                self.ids.add(value)
            elif key in ('href', 'src') and value and not urlsplit(value).scheme \
                    and not value.startswith('//'):
                self.links.append(value)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding='utf-8'))
    return page


def broken_links(root: Path) -> list[str]:
    """Each internal link of the site under root that does not resolve, as 'page: link'."""
    pages = {path.resolve(): _parse(path) for path in root.rglob('*.html')}
    broken = []
    for path, page in sorted(pages.items()):
        for link in page.links:
            parts = urlsplit(link)
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            if not target.exists():
                broken.append(f'{path.relative_to(root.resolve())}: {link} (no such file)')
            elif parts.fragment and target in pages \
                    and unquote(parts.fragment) not in pages[target].ids:
                broken.append(f'{path.relative_to(root.resolve())}: {link} (no such anchor)')
    return broken


def main() -> int:
    """Print each broken link; exit 1 if there is one."""
    root = Path(sys.argv[1] if len(sys.argv) > 1 else 'docs/_build/html')
    if not root.is_dir():
        print(f'check_links: error: {root} is not a built site; run sphinx-build first')
        return 1
    broken = broken_links(root)
    for line in broken:
        print(f'check_links: broken link in {line}')
    count = sum(len(_parse(p).links) for p in root.rglob('*.html'))
    print(f'check_links: {count} internal links checked, {len(broken)} broken')
    return 1 if broken else 0


if __name__ == '__main__':
    sys.exit(main())
