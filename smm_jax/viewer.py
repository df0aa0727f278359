"""brax's interactive 3-D viewer (``brax.io.html``, three.js) of each skill's episode, on one page
with a skill selector.

    episodes = SkillRollout(cfg, env, frames=T)(policy, key)       # smm_jax.video
    write(run_dir / "viewer.html", env, episodes, skills, title)

brax's viewer draws a brax ``System`` (the geoms of a MuJoCo model) and the bodies' poses
(``state.x``) step by step; an env whose physics is a MuJoCo model as a brax ``PipelineEnv`` has
both (ant_star, fetch, brax:NAME). point_star, two_state and bandit have neither, so they have no
page (their video is top-down). Each skill's episode is one page of brax's (``brax.io.html.render``),
kept in this page as a string and shown in an iframe when the selector picks it: one WebGL viewer
runs at a time. An episode that ends (a terminating env) stops at its last step.

Offline: the system and the episodes are in the file, but brax's page loads its JavaScript when it
opens (three.js, lil-gui, pako and es-module-shims from unpkg.com, brax's own viewer.js from
cdn.jsdelivr.net, pinned to the installed brax's version): without a network connection it stays
blank.
"""
from __future__ import annotations

import html as html_text
import json

from smm_jax.video import mj_model, shown_step

NEEDS = "an env with a brax System (a MuJoCo model in a brax PipelineEnv: ant_star, fetch, brax:NAME)"
OFFLINE = ("opening it needs a network connection: brax's viewer loads three.js and its own "
           "JavaScript from public CDNs (unpkg.com, cdn.jsdelivr.net)")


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


def page(env, episodes: dict, skills, title: str) -> str:
    """The page: a skill selector over brax's viewer of each skill's episode."""
    from brax.io import html as brax_html

    sys = getattr(env, "unwrapped", env).sys
    docs = {f"z = {z}": brax_html.render(sys, skill_states(episodes, i), height="100vh", colab=False)
            for i, z in enumerate(skills)}
    options = "".join(f'<option value="{html_text.escape(k)}">skill {html_text.escape(k)}</option>'
                      for k in docs)
    data = json.dumps(docs).replace("</", "<\\/")      # no "</script>" inside the JSON block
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
<small>brax's viewer: drag to turn, scroll to zoom; {html_text.escape(OFFLINE)}</small></div>
<iframe id="view" title="brax viewer"></iframe>
<script type="application/json" id="skills">{data}</script>
<script>
  const docs = JSON.parse(document.getElementById("skills").textContent);
  const select = document.getElementById("skill"), view = document.getElementById("view");
  const show = () => {{ view.srcdoc = docs[select.value]; }};
  select.addEventListener("change", show);
  show();
</script>
</body>
</html>
"""


def write(path, env, episodes: dict, skills, title: str):
    """Writes ``page(...)`` to ``path`` atomically; returns the path."""
    from pathlib import Path

    from smm_jax.runs import atomic_write_text

    atomic_write_text(path, page(env, episodes, skills, title))
    return Path(path)
