"""Config files and ``--set`` pairs: what the CLI and the experiment scripts read into dotted keys.

A file is TOML, YAML or JSON (safe loaders only); nested sections and dotted keys both work. A
mistake is a one-line ConfigError naming the file or the pair.
"""
from __future__ import annotations

import json
from pathlib import Path

from smm_jax.config import ConfigError

def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def load_config_file(path) -> dict:
    """Flat {dotted key: value} from a TOML, YAML or JSON file (safe loaders only; nested sections
    and dotted keys both work)."""
    p = Path(path)
    suffix = p.suffix.lower()
    kinds = {".toml": "TOML", ".yaml": "YAML", ".yml": "YAML", ".json": "JSON"}
    if suffix not in kinds:
        raise ConfigError(f"--config {p}: unknown format {suffix or '(no suffix)'!r}; use .toml, .yaml or "
                          ".json")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"--config {p}: cannot read ({e.strerror})") from None
    kind = kinds[suffix]
    try:
        text = raw.decode("utf-8")
        if kind == "TOML":
            import tomllib

            data = tomllib.loads(text)
        elif kind == "YAML":
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except UnicodeDecodeError:
        raise ConfigError(f"--config {p}: not UTF-8 text") from None
    except Exception as e:  # each loader has its own error type
        msg = " ".join(str(e).split())
        raise ConfigError(f"--config {p}: malformed {kind}: {msg[:200]}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"--config {p}: expected a table of config keys, got a {type(data).__name__}")
    return _flatten(data)


def parse_sets(items: list[str]) -> dict:
    """{key: value string} from ``KEY=VALUE`` items; the config coerces each value to its field's type."""
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. --set smm.num_skills=8")
        out[key.strip()] = value
    return out
