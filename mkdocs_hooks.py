"""mkdocs hooks: run the tutorial notebook when asked; links to repository files outside `docs/` as text.

`JAXGEAR_DOCS_EXECUTE=1` (what `make docs` sets) makes mkdocs-jupyter execute the notebooks
while building (`!ENV` in mkdocs.yml would hand the plugin the integer 1, which its `execute`
option, a bool, refuses; so the flag is read here). Unset, `0` or `false`: rendered as committed.

The pages are also read on GitHub and in a checkout, where `[examples/x.py](../examples/x.py)`
opens the script; the site holds only `docs/`, so such a link would be dead there and strict
mode (rightly) reports it. This hook keeps the link's text (which names the file) and drops the
target, only for targets that resolve outside the docs tree; every other link, image and anchor
is still validated by `mkdocs build --strict`.
"""

from __future__ import annotations

import os
import posixpath
import re

_LINK = re.compile(r"(?<!!)\[([^\]\n]*)\]\(([^)\s]+)\)")


def on_config(config):
    flag = os.environ.get("JAXGEAR_DOCS_EXECUTE", "").strip().lower()
    config.plugins["mkdocs-jupyter"].config["execute"] = flag in ("1", "true", "yes", "on")
    return config


def _outside_docs(page_uri: str, target: str) -> bool:
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith(("/", "#")):
        return False
    path = target.split("#", 1)[0].split("?", 1)[0]
    return posixpath.normpath(posixpath.join(posixpath.dirname(page_uri), path)).startswith("../")


def on_page_markdown(markdown: str, page, config, files) -> str:
    uri = page.file.src_uri
    return _LINK.sub(lambda m: m.group(1) if _outside_docs(uri, m.group(2)) else m.group(0), markdown)
