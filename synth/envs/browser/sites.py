"""A small seeded multi-site web: domains, linked pages with long text, and forms.

Everything is generated from a seed by :func:`generate_web`, so the same seed gives the same
web byte for byte, and a curriculum can grow the web by asking for more domains or pages.
Pages are plain HTML with inline CSS and no scripts or sub-resources (one request a page,
nothing that animates), which keeps screenshots deterministic and page loads fast.

Host names end in :data:`TLD` and are mapped to 127.0.0.1 by Chromium's host resolver rules;
the local server picks the site from the ``Host`` header.
"""

from __future__ import annotations

import html
import random
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

TLD = "synth.test"
#: Domain names in the order they are handed out.
DOMAIN_NAMES: tuple[str, ...] = (
    "news",
    "wiki",
    "shop",
    "forms",
    "blog",
    "docs",
    "travel",
    "recipes",
    "music",
    "science",
    "sports",
    "garden",
)
#: Host that serves task pages (forms, instructions) next to the generated sites.
TASK_HOST = f"tasks.{TLD}"
#: Host that serves a user's own folder of HTML (``start_url`` pointing at a local path).
LOCAL_HOST = f"local.{TLD}"

_WORDS = (
    "river stone garden window market letter silver forest harbour lantern meadow bridge "
    "copper signal winter summer paper engine orchard valley tower mirror candle planet "
    "thunder ribbon pepper violet basket castle feather island marble ocean pillow rocket "
    "saddle timber velvet wagon yellow zebra anchor blossom cobalt desert ember falcon glacier "
    "hollow ivory jungle kettle lemon maple nectar olive pebble quartz raven shadow tulip "
    "umber vessel willow amber beacon cedar dune echo fern grove heron indigo juniper"
).split()
_VERBS = (
    "carries follows shapes watches gathers finds holds marks crosses opens reaches guards "
    "lifts paints measures builds keeps turns joins greets"
).split()
_ADJS = (
    "quiet bright narrow ancient gentle hidden golden distant rapid silent tall broad curious "
    "steady hollow careful"
).split()
#: Values that text fields ask for; each is one token of a key vocabulary.
FORM_TOKENS: tuple[str, ...] = (
    "alice",
    "bob",
    "carol",
    "dave",
    "erin",
    "frank",
    "grace",
    "heidi",
    "oscar",
    "peggy",
)
FORM_CHOICES: tuple[str, ...] = ("red", "green", "blue", "yellow", "purple", "orange")

_CSS = """
body{margin:0;font-family:DejaVu Sans,sans-serif;font-size:16px;line-height:1.5;
background:#fdfdf8;color:#202020;caret-color:transparent}
header{background:#2b4a6f;color:#fff;padding:8px 16px;font-size:20px}
main{padding:8px 24px}
a{color:#1a4fd6}
a:hover{background:#ffe680}
p{margin:0 0 14px 0}
nav a{display:inline-block;margin:4px 10px 4px 0}
.task{background:#fff3c4;border:2px solid #d9a400;padding:8px 12px;margin:8px 0;font-size:18px}
.field{margin:10px 0;font-size:20px}
.field label{display:inline-block;min-width:150px}
input[type=text]{font-size:22px;width:260px;padding:6px;border:3px solid #777}
input[type=text]:focus{border-color:#e0360b;background:#fff4ef;outline:none}
input.hint{text-align:center}
input.hint::placeholder{color:#b05a00;opacity:1}
input[type=checkbox]{width:32px;height:32px;vertical-align:middle}
select{font-size:20px;width:200px;border:3px solid #777}
select:focus{border-color:#e0360b;outline:none}
button{font-size:24px;padding:10px 36px;background:#2f8f46;color:#fff;border:0}
.big{font-size:28px}
.target{font-size:24px;background:#eef5ff}
"""


@dataclass(frozen=True)
class FormField:
    """One field of a generated form.

    Attributes:
        name: The field's ``name`` (submitted key).
        label: Label shown next to it.
        kind: ``"text"``, ``"checkbox"`` or ``"select"`` (a list box, so options are
            clickable in the frame; headless Chromium does not draw native drop-down popups).
        target: The value the task asks for (``"on"`` for a ticked checkbox).
        options: The options of a ``select``.
        autofocus: Whether the field has focus when the page loads.
    """

    name: str
    label: str
    kind: Literal["text", "checkbox", "select"]
    target: str
    options: tuple[str, ...] = ()
    autofocus: bool = False


@dataclass(frozen=True)
class Form:
    """A form of one or more pages; the last page's submit completes it.

    Attributes:
        form_id: Identifier used in its URLs (``/form/<id>/<page>``, ``/submit/<id>/<page>``).
        title: Heading.
        pages: The fields of each page.
        host: Host that serves it.
        hint: Show each text field's target value inside the field (a centred placeholder), so an
            observer whose view is a small crop round the cursor sees what to type once it is there.
    """

    form_id: str
    title: str
    pages: tuple[tuple[FormField, ...], ...]
    host: str = TASK_HOST
    hint: bool = False

    @property
    def fields(self) -> tuple[FormField, ...]:
        """All fields, page by page."""
        return tuple(f for page in self.pages for f in page)

    def url(self, page: int = 0) -> str:
        """Absolute URL of page ``page`` (0-based), port-less (the env adds its port)."""
        return f"http://{self.host}/form/{self.form_id}/{page}"

    def instruction(self) -> str:
        """Human-readable instruction listing every target value."""
        parts = []
        for f in self.fields:
            if f.kind == "checkbox":
                parts.append(f"tick {f.label}")
            else:
                parts.append(f"{f.label} = {f.target}")
        return "Fill in: " + "; ".join(parts) + ". Then press Submit."


@dataclass
class Web:
    """A generated web: pages by ``(host, path)`` and the forms it serves.

    Attributes:
        seed: The seed it was generated from.
        pages: HTML by ``(host, path)``.
        forms: Forms by id.
        titles: Page titles by ``(host, path)``.
        sentences: The sentences of each text page, by ``(host, path)``.
    """

    seed: int
    pages: dict[tuple[str, str], str] = field(default_factory=dict)
    forms: dict[str, Form] = field(default_factory=dict)
    titles: dict[tuple[str, str], str] = field(default_factory=dict)
    sentences: dict[tuple[str, str], list[str]] = field(default_factory=dict)

    @property
    def hosts(self) -> list[str]:
        """Every host with at least one page, sorted."""
        return sorted({h for h, _ in self.pages} | {f.host for f in self.forms.values()})

    def add_page(self, host: str, path: str, title: str, body: str) -> str:
        """Add (or replace) a page and return its port-less URL."""
        self.pages[(host, path)] = page_html(title, body)
        self.titles[(host, path)] = title
        return f"http://{host}{path}"

    def add_form(self, form: Form) -> str:
        """Register a form (served at ``form.url(page)``) and return its first page's URL."""
        self.forms[form.form_id] = form
        return form.url(0)

    def render(self, host: str, path: str) -> str | None:
        """HTML for a GET, or None if there is no such page."""
        page = self.pages.get((host, path))
        if page is not None:
            return page
        parts = path.strip("/").split("/")
        if len(parts) == 3 and parts[0] == "form" and parts[1] in self.forms:
            form = self.forms[parts[1]]
            if form.host == host and parts[2].isdigit() and int(parts[2]) < len(form.pages):
                return form_html(form, int(parts[2]))
        if len(parts) == 2 and parts[0] == "done" and parts[1] in self.forms:
            return page_html("Thank you", "<p class='big'>Thank you, your form was received.</p>")
        return None


def page_html(title: str, body: str) -> str:
    """Wrap a body in the common page template."""
    t = html.escape(title)
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>{t}</title><style>{_CSS}</style></head>"
        f"<body><header>{t}</header><main>{body}</main></body></html>"
    )


def form_html(form: Form, page: int) -> str:
    """HTML of page ``page`` of ``form``: the instruction, its fields and a submit button."""
    rows = []
    for f in form.pages[page]:
        af = " autofocus" if f.autofocus else ""
        label = html.escape(f.label)
        if f.kind == "text":
            hint = f" class='hint' placeholder='{html.escape(f.target)}'" if form.hint else ""
            control = f"<input type='text' name='{f.name}' id='{f.name}' autocomplete='off'{hint}{af}>"
        elif f.kind == "checkbox":
            control = f"<input type='checkbox' name='{f.name}' id='{f.name}'{af}>"
        else:
            opts = "".join(f"<option value='{o}'>{o}</option>" for o in f.options)
            control = (
                f"<select name='{f.name}' id='{f.name}' size='{len(f.options)}'{af}>{opts}</select>"
            )
        rows.append(f"<div class='field'><label for='{f.name}'>{label}</label>{control}</div>")
    last = page == len(form.pages) - 1
    button = "Submit" if last else "Next"
    step = f" (page {page + 1} of {len(form.pages)})" if len(form.pages) > 1 else ""
    body = (
        f"<div class='task'>{html.escape(form.instruction())}{step}</div>"
        f"<form method='post' action='/submit/{form.form_id}/{page}'>"
        + "".join(rows)
        + f"<div class='field'><button type='submit' id='submit'>{button}</button></div></form>"
    )
    return page_html(form.title, body)


class TextGen:
    """Deterministic pseudo-English.

    Args:
        rng: A numpy Generator (one draw seeds a private ``random.Random``, which is ~50x
            faster than numpy for picking single words) or an int seed.
    """

    def __init__(self, rng: np.random.Generator | int):
        seed = rng if isinstance(rng, (int, np.integer)) else int(rng.integers(2**63))
        self.rng = random.Random(int(seed))

    def word(self) -> str:
        """One noun."""
        return self.rng.choice(_WORDS)

    def title(self) -> str:
        """A two or three word title in title case."""
        n = self.rng.randint(2, 3)
        return " ".join(self.word().capitalize() for _ in range(n))

    def sentence(self) -> str:
        """One sentence of 6 to 14 words ending in a full stop."""
        r = self.rng
        words = ["The", r.choice(_ADJS), self.word(), r.choice(_VERBS), "the", self.word()]
        for _ in range(r.randint(0, 3)):
            words += [r.choice(("near", "under", "beyond", "with", "past")), "a"]
            words += [r.choice(_ADJS), self.word()]
        return " ".join(words) + "."

    def paragraph(self, n: int) -> list[str]:
        """``n`` sentences."""
        return [self.sentence() for _ in range(n)]


def generate_web(
    seed: int, n_domains: int = 4, pages_per_domain: int = 6, paragraphs: int = 8
) -> Web:
    """Generate a web of linked sites from a seed.

    Each domain has an index page linking to all its pages and to the other domains' indexes;
    each page has a title, ``paragraphs`` paragraphs of long text (to scroll and select), links
    inside the text to pages of the same domain and one to another domain. The ``forms``
    domain, if present, also serves a contact form (single page) and a sign-up form (two pages).

    Args:
        seed: Seed; the same seed gives the same web.
        n_domains: How many domains (at most ``len(DOMAIN_NAMES)``).
        pages_per_domain: Pages below each index.
        paragraphs: Paragraphs of text per page.

    Returns:
        The :class:`Web`.

    Raises:
        ValueError: sizes out of range.
    """
    if not 1 <= n_domains <= len(DOMAIN_NAMES):
        raise ValueError(f"n_domains must be in 1..{len(DOMAIN_NAMES)}, got {n_domains}.")
    if pages_per_domain < 1 or paragraphs < 1:
        raise ValueError(
            "pages_per_domain and paragraphs must be >= 1, got "
            f"{pages_per_domain} and {paragraphs}."
        )
    gen = TextGen(int(seed))
    web = Web(seed=seed)
    hosts = [f"{d}.{TLD}" for d in DOMAIN_NAMES[:n_domains]]
    slugs = {h: [f"/p/{gen.word()}-{i}" for i in range(pages_per_domain)] for h in hosts}
    titles = {(h, s): gen.title() for h in hosts for s in slugs[h]}
    # one pass per host in this order (index, pages, forms): the seed's draws depend on it
    for h in hosts:
        _add_index_page(web, gen, h, hosts, slugs[h], titles)
        for s in slugs[h]:
            _add_text_page(web, gen, h, s, hosts, slugs[h], titles, paragraphs)
        if h.startswith("forms."):
            _add_forms(web, gen.rng, h)
    return web


def _add_index_page(web: Web, gen: TextGen, h: str, hosts: list[str], slugs: list[str],
                    titles: dict[tuple[str, str], str]) -> None:
    """A domain's index: links to the other domains, an intro, its pages (and the forms)."""
    name = h.split(".")[0].capitalize()
    items = "".join(f"<li><a href='{s}'>{html.escape(titles[(h, s)])}</a></li>" for s in slugs)
    others = "".join(f"<a href='http://{o}/'>{o.split('.')[0]}</a>" for o in hosts if o != h)
    intro = " ".join(gen.paragraph(3))
    extra = ""
    if h.startswith("forms."):
        extra = "<p><a href='/form/contact/0'>Contact form</a> <a href='/form/signup/0'>Sign up</a></p>"
    web.add_page(h, "/", f"{name} home", f"<nav>{others}</nav><p>{intro}</p>{extra}<ul>{items}</ul>")
    web.sentences[(h, "/")] = []


def _add_text_page(web: Web, gen: TextGen, h: str, s: str, hosts: list[str], slugs: list[str],
                   titles: dict[tuple[str, str], str], paragraphs: int) -> None:
    """A page of long text with links inside it to its domain and one to another domain."""
    rng = gen.rng
    paras, sents = [], []
    for _ in range(paragraphs):
        ps = gen.paragraph(rng.randint(3, 6))
        sents += ps
        text = html.escape(" ".join(ps))
        if rng.random() < 0.5:
            target = rng.choice(slugs)
            text += f" See <a href='{target}'>{html.escape(titles[(h, target)])}</a>."
        paras.append(f"<p>{text}</p>")
    other = rng.choice([o for o in hosts if o != h] or [h])
    paras.insert(
        rng.randint(0, len(paras)),
        f"<p>Elsewhere: <a href='http://{other}/'>{other.split('.')[0]} home</a>.</p>",
    )
    web.add_page(h, s, titles[(h, s)], "<nav><a href='/'>home</a></nav>" + "".join(paras))
    web.sentences[(h, s)] = sents


def _add_forms(web: Web, rng, h: str) -> None:
    """The ``forms`` domain's contact form (one page) and sign-up form (two pages)."""
    web.add_form(Form("contact", "Contact", (
        (FormField("name", "Name", "text", rng.choice(FORM_TOKENS)),
         FormField("agree", "Agree", "checkbox", "on")),
    ), host=h))
    web.add_form(Form("signup", "Sign up", (
        (FormField("user", "User", "text", rng.choice(FORM_TOKENS)),),
        (FormField("colour", "Colour", "select", rng.choice(FORM_CHOICES[:4]), FORM_CHOICES[:4]),),
    ), host=h))
