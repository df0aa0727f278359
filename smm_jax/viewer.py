"""brax's interactive 3-D viewer (``brax.io.html``, three.js) of each skill's episode, on one page
with a skill selector.

    episodes = SkillRollout(cfg, env, frames=T)(policy, key)       # smm_jax.video
    write(run_dir / "viewer.html", env, episodes, skills, title)   # js_dir=DIR: opens offline

brax's viewer draws a brax ``System`` (the geoms of a MuJoCo model) and the bodies' poses
(``state.x``) step by step; an env whose physics is a MuJoCo model as a brax ``PipelineEnv`` has
both (ant_star, fetch, brax:NAME). point_star, two_state and bandit have neither, so they have no
page (their video is top-down). Each skill's episode is one page of brax's (``brax.io.html.render``),
kept in this page as a string and shown in an iframe when the selector picks it: one WebGL viewer
runs at a time. An episode that ends (a terminating env) stops at its last step.

JavaScript: brax's page loads it when it opens (three.js, lil-gui, pako and es-module-shims from
unpkg.com and cdn.jsdelivr.net at the versions its ``visualizer/index.html`` names, brax's own viewer
modules from cdn.jsdelivr.net, pinned to the installed brax's version): by default the page needs a
network connection. With ``js_dir`` (``eval --html --js-dir DIR``) the page holds that JavaScript
itself and opens offline: brax's modules from the installed brax, the others from DIR, laid out as
their CDN paths (DIR/three@0.150.1/build/three.module.js, ...; lil-gui's ``+esm`` is its
package.json's ``module``). ``python -m smm_jax.viewer --fetch-js DIR`` fills DIR from the npm
registry (``npm pack``). In the page each module becomes a blob: URL once, and each skill's import
map and script tags point at them (a page opened from a file cannot load ES modules from files
beside it in Chromium: their origin is null, so CORS refuses them).
"""
from __future__ import annotations

import html as html_text
import json
import re
from pathlib import Path

from smm_jax.video import mj_model, shown_step

NEEDS = "an env with a brax System (a MuJoCo model in a brax PipelineEnv: ant_star, fetch, brax:NAME)"
OFFLINE = ("opening it needs a network connection: brax's viewer loads three.js and its own "
           "JavaScript from public CDNs (unpkg.com, cdn.jsdelivr.net)")
LOCAL = "it opens offline: its JavaScript is in the page (--js-dir)"
CDN = re.compile(r'https://(?:unpkg\.com|cdn\.jsdelivr\.net/npm)/([\w.-]+@[\w.-]+)/([^"\s]*)')
IMPORT = re.compile(r"""(\bfrom\s*|\bimport\s*)(['"])([^'"]+)\2""")
IMPORT_MAP = re.compile(r'(<script type="importmap">)(.*?)(</script>)', re.S)


class JSError(ValueError):
    """Local JavaScript for the offline page that is missing or cannot be fetched; one line."""


def supported(env) -> bool:
    """Whether brax's viewer can draw ``env`` (it has a brax System and body poses)."""
    return mj_model(env) is not None


def skill_states(episodes: dict, i: int) -> list:
    """Skill i's episode (``SkillRollout`` output with ``physics``) as brax States, up to its end."""
    import jax
    from brax import base

    ph = episodes["physics"]
    last = int(shown_step(episodes["alive"])[i, -1])
    pick = lambda t: jax.tree.map(lambda a: a[i, t], ph)
    return [base.State(q=s["q"], qd=s["qd"], x=s["x"], xd=s["xd"], contact=None)
            for s in map(pick, range(last + 1))]


# --- the offline page's JavaScript ------------------------------------------------------------------

def _brax_files() -> tuple[str, dict]:
    """brax's page template, and its viewer modules {name: source} from the installed brax."""
    from importlib import resources

    d = resources.files("brax") / "visualizer"
    return (d / "index.html").read_text(), {p.name: p.read_text() for p in (d / "js").iterdir()
                                             if p.name.endswith(".js")}


def packages() -> list[str]:
    """The npm packages (name@version) brax's page loads from CDNs."""
    return sorted({m.group(1) for m in CDN.finditer(_brax_files()[0])})


def plan(js_dir) -> tuple[dict, dict, dict]:
    """(import map, {script URL: module}, {module: brax's source or None}) of the offline page; a
    module is its path under ``js_dir`` (brax's: brax@VERSION/NAME.js, its relative imports made bare)."""
    import brax

    index, brax_js = _brax_files()
    own = f"brax@{brax.__version__}"
    bare = lambda m: m[1] + m[2] + re.sub(r"^\./", own + "/", m[3]) + m[2]
    mods = {f"{own}/{n}": IMPORT.sub(bare, s) for n, s in brax_js.items()}
    specs = {m[3] for s in mods.values() for m in IMPORT.finditer(s)}

    def local(url: str) -> str:
        pkg, path = CDN.fullmatch(url).groups()
        if path in ("", "+esm"):                         # the package's ES module
            meta = json.loads(_need(js_dir, f"{pkg}/package.json").read_text())
            path = meta.get("module") or meta["main"]
        return f"{pkg}/{path}"

    imports = {}
    for spec, url in json.loads(IMPORT_MAP.search(index)[2])["imports"].items():
        if not CDN.fullmatch(url):                       # brax's viewer.js ({{ js_url }})
            imports[spec] = f"{own}/viewer.js"
        elif spec.endswith("/"):                         # a prefix: the files brax imports under it
            imports.update({s: local(url) + s[len(spec):] for s in specs if s.startswith(spec)})
        else:
            imports[spec] = local(url)
    imports.update({s: s for s in specs if s.startswith(own + "/")})
    scripts = {m[1]: local(m[1]) for m in re.finditer(r'<script[^>]* src="([^"]+)"', index)}
    files = {m: None for m in [*imports.values(), *scripts.values()] if m not in mods}
    return imports, scripts, {**files, **mods}


def _need(js_dir, name: str) -> Path:
    path = Path(js_dir) / name
    if not path.is_file():
        raise JSError(f"--js-dir {js_dir} lacks {name} (brax's viewer needs {', '.join(packages())} "
                      f"there; fetch them with: python -m smm_jax.viewer --fetch-js {js_dir})")
    return path


def check_js(js_dir) -> dict:
    """``plan(js_dir)``'s modules {module: brax's source, or the path of the file in ``js_dir``};
    JSError naming the first file missing."""
    return {m: s if s is not None else _need(js_dir, m) for m, s in plan(js_dir)[2].items()}


def local_js(js_dir) -> tuple[dict, dict, dict]:
    """``plan(js_dir)`` with every module's source read; JSError naming the first file missing."""
    imports, scripts, _ = plan(js_dir)
    return imports, scripts, {m: s if isinstance(s, str) else s.read_text()
                              for m, s in check_js(js_dir).items()}


def _offline(doc: str, imports: dict, scripts: dict) -> str:
    """brax's page with its import map and script tags pointing at placeholders "js:MODULE"."""
    imap = json.dumps({"imports": {s: f"js:{m}" for s, m in imports.items()}}, indent=1)
    doc = IMPORT_MAP.sub(lambda m: m[1] + imap + m[3], doc, count=1)
    for url, m in scripts.items():
        doc = doc.replace(f'src="{url}"', f'src="js:{m}"')
    if CDN.search(doc) or "cdn.jsdelivr.net/gh/" in doc:
        raise JSError(f"brax's page loads {(CDN.search(doc) or ['cdn.jsdelivr.net/gh'])[0]}, which "
                      "the offline page does not replace")
    return doc


# --- the page ----------------------------------------------------------------------------------------

def _script_json(obj) -> str:
    return json.dumps(obj).replace("<", "\\u003c")     # no "</script>" or "<!--" inside a JSON block


def page(env, episodes: dict, skills, title: str, js_dir=None) -> str:
    """The page: a skill selector over brax's viewer of each skill's episode; with ``js_dir`` its
    JavaScript inlined (see the module's doc)."""
    from brax.io import html as brax_html

    imports, scripts, js = local_js(js_dir) if js_dir is not None else ({}, {}, {})
    sys = getattr(env, "unwrapped", env).sys
    docs = {f"z = {z}": brax_html.render(sys, skill_states(episodes, i), height="100vh", colab=False)
            for i, z in enumerate(skills)}
    if js_dir is not None:
        docs = {k: _offline(d, imports, scripts) for k, d in docs.items()}
    options = "".join(f'<option value="{html_text.escape(k)}">skill {html_text.escape(k)}</option>'
                      for k in docs)
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{html_text.escape(title)}</title>
<style>
  body {{ margin: 0; font-family: sans-serif; }}
  #bar {{ padding: 6px 10px; font-size: 14px; }}
  #bar small {{ color: #666; margin-left: 1em; }}
  #view {{ border: 0; width: 100vw; height: calc(100vh - 36px); display: block; }}
</style>
</head>
<body>
<div id="bar">{html_text.escape(title)} &nbsp; <select id="skill">{options}</select>
<small>brax's viewer: drag to turn, scroll to zoom; {html_text.escape(OFFLINE if js_dir is None else LOCAL)}
</small></div>
<iframe id="view" title="brax viewer"></iframe>
<script type="application/json" id="skills">{_script_json(docs)}</script>
<script type="application/json" id="js">{_script_json(js)}</script>
<script>
  const docs = JSON.parse(document.getElementById("skills").textContent);
  const js = JSON.parse(document.getElementById("js").textContent), url = {{}};
  for (const m in js) url[m] = URL.createObjectURL(new Blob([js[m]], {{type: "text/javascript"}}));
  const select = document.getElementById("skill"), view = document.getElementById("view");
  const show = () => {{
    view.srcdoc = docs[select.value].replace(/"js:([^"]+)"/g, (_, m) => JSON.stringify(url[m]));
  }};
  select.addEventListener("change", show);
  show();
</script>
</body>
</html>
"""


def write(path, env, episodes: dict, skills, title: str, js_dir=None):
    """Writes ``page(...)`` to ``path`` atomically; returns the path."""
    from smm_jax.runs import atomic_write_text

    atomic_write_text(path, page(env, episodes, skills, title, js_dir))
    return Path(path)


# --- python -m smm_jax.viewer --fetch-js DIR ----------------------------------------------------------

def fetch_js(js_dir) -> list[Path]:
    """Fills ``js_dir`` with the files of ``plan`` from the npm registry (``npm pack NAME@VERSION``,
    the files the page needs unpacked to DIR/NAME@VERSION/); returns them."""
    import contextlib
    import shutil
    import subprocess
    import tarfile
    import tempfile

    npm, pkgs = shutil.which("npm"), packages()
    if npm is None:
        raise JSError(f"npm not found (install Node.js): it fetches {', '.join(pkgs)} into {js_dir}")
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as opened:
        tars = {}
        for pkg in pkgs:
            p = subprocess.run([npm, "pack", pkg, "--pack-destination", tmp, "--silent"],
                               capture_output=True, text=True)
            if p.returncode != 0:
                raise JSError(f"npm pack {pkg} failed: {(p.stderr.strip().splitlines() or ['?'])[-1]}")
            tars[pkg] = opened.enter_context(tarfile.open(Path(tmp) / p.stdout.split()[-1]))

        def unpack(name: str) -> Path:
            pkg, _, inner = name.partition("/")
            out = Path(js_dir) / name
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(tars[pkg].extractfile(f"package/{inner}").read())
            return out

        got = [unpack(f"{pkg}/package.json") for pkg in pkgs]
        got += [unpack(m) for m, s in plan(js_dir)[2].items() if s is None]
    return got


def main(argv=None) -> int:
    import argparse
    import contextlib
    import io
    import sys

    ap = argparse.ArgumentParser(prog="python -m smm_jax.viewer", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fetch-js", metavar="DIR", required=True,
                    help="fetch the JavaScript of brax's viewer from the npm registry into DIR, for "
                         "smm-jax eval RUN --html --js-dir DIR")
    args = ap.parse_args(argv)
    with contextlib.redirect_stdout(io.StringIO()):     # brax's "Failed to import warp" on stdout
        import brax  # noqa: F401
    try:
        got = fetch_js(args.fetch_js)
    except (JSError, OSError, KeyError) as e:
        print(f"{ap.prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print("\n".join(map(str, got)))
    print(f"then: smm-jax eval RUN --html --js-dir {args.fetch_js}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
