"""A build's identity: everything that decides the bytes of a dataset folder.

The identity of a build is its whole version config (version, profile, the
furniture subset ``--furniture``/``--limit`` chose, every enumeration, view and
pair setting), the pinned sha256 of each IKEA furniture's source files, the
procedural generator's version when generated furniture are in it, the code
version, and the versions of the libraries that decide bytes
(:mod:`builder.environment`: Embree, OpenCV, numpy, pyarrow...). Worker count,
executor, ``--assets`` path and ``--keep-going`` are not part of it: they never
change the bytes.

Where it is kept. While a build runs, ``.build/identity.json`` holds the whole
identity and every completion record carries its digest, so a resumed build
never reuses records of another config or other libraries. A finished dataset
keeps no extra file: its ``dataset_info.json`` already holds the config, the code
version, the generator, the libraries (``environment``) and the checksums of the
sources read, and :meth:`Identity.check_info` compares those.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass

import builder
from builder import assets, environment, procedural

_GENERATOR = re.compile(r"procedural generator v(\d+)")


def _canonical(doc) -> dict:
    """``doc`` as JSON would give it back (tuples become lists), so both sides compare."""
    return json.loads(json.dumps(doc, sort_keys=True, default=str))


@dataclass(frozen=True)
class Identity:
    """What a dataset folder was, or is to be, built from.

    Attributes
    ----------
    config : dict
        ``VersionConfig.to_dict()`` as JSON.
    code_version : str
        ``builder.__version__``.
    sources : dict
        IKEA furniture id -> {source file: pinned sha256}.
    generator : int or None
        Procedural generator version, when the config has generated furniture.
    environment : dict or None
        :func:`builder.environment.installed` (``None``: not recorded, an older folder).
    """

    config: dict
    code_version: str
    sources: dict
    generator: int | None
    environment: dict | None = None

    @classmethod
    def of(cls, cfg) -> Identity:
        """The identity of a build of ``cfg`` (a :class:`builder.versions.VersionConfig`)."""

        ikea = {f.id for f in cfg.furniture if f.source == "ikea"}
        sources: dict[str, dict[str, str]] = {fid: {} for fid in sorted(ikea)}
        if ikea:
            for rel, digest in assets.pinned_files().items():
                fid = rel.split("/")[0].removesuffix(".xml")
                if fid in sources:
                    sources[fid][rel] = digest
        generator = None
        if any(f.source == "procedural" for f in cfg.furniture):

            generator = int(procedural.GENERATOR_VERSION)
        return cls(_canonical(cfg.to_dict()), builder.__version__, sources, generator,
                   _canonical(environment.installed()))

    @property
    def digest(self) -> str:
        doc = {
            "config": self.config,
            "code_version": self.code_version,
            "sources": self.sources,
            "generator": self.generator,
            "environment": self.environment,
        }
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()

    def to_json(self) -> dict:
        return {
            "digest": self.digest,
            "config": self.config,
            "code_version": self.code_version,
            "sources": self.sources,
            "generator": self.generator,
            "environment": self.environment,
        }

    @classmethod
    def from_json(cls, doc: dict) -> Identity:
        """Inverse of :meth:`to_json`; KeyError or TypeError on a malformed document."""
        return cls(doc["config"], doc["code_version"], doc["sources"], doc["generator"],
                   doc.get("environment"))

    # ------------------------------------------------------------ comparisons
    def differences(self, other: Identity) -> list[str]:
        """What differs between ``other`` (found in a folder) and ``self`` (asked), in words."""
        out = _config_differences(other.config, self.config)
        if other.code_version != self.code_version:
            out.append(f"code version {other.code_version} there, {self.code_version} here")
        if other.generator != self.generator:
            out.append(f"procedural generator v{other.generator} there, v{self.generator} here")
        if other.sources != self.sources:
            out.append("other source checksums")
        if other.environment != self.environment:
            out += environment.differences(other.environment, self.environment)
        if not out and other.digest != self.digest:
            out.append("other identity")
        return out

    def check_info(self, info: dict) -> list[str]:
        """What differs between a built dataset's ``dataset_info.json`` and ``self``.

        The config, code version and libraries (``environment``) must be equal; every
        source file the dataset read must have the sha256 pinned for it; the generator
        version named in its sources must be this one (when it built generated furniture).
        """
        if not isinstance(info, dict) or not isinstance(info.get("config"), dict):
            return ["dataset_info.json has no config"]
        config = {k: v for k, v in info["config"].items() if k != "cap"}
        out = _config_differences(config, self.config)
        if info.get("code_version") != self.code_version:
            out.append(f"code version {info.get('code_version')} there, {self.code_version} here")
        names = " ".join(str(s.get("name", "")) for s in info.get("sources", []) or [])
        found = _GENERATOR.search(names)
        if found and int(found.group(1)) != self.generator:
            out.append(f"procedural generator v{found.group(1)} there, v{self.generator} here")
        for fid, files in sorted((info.get("source_files") or {}).items()):
            pinned = self.sources.get(fid, {})
            if any(pinned.get(name, digest) != digest for name, digest in files.items()):
                out.append(f"source files of {fid} differ from the pinned ones")
                break
        if self.environment is not None:
            out += environment.differences(info.get("environment"), self.environment)
        return out


def _config_differences(there: dict, here: dict) -> list[str]:
    out = []
    for key in ("version", "profile"):
        if there.get(key) != here.get(key):
            out.append(f"{key} {there.get(key)!r} there, {here.get(key)!r} asked")
    a = [f.get("id") for f in there.get("furniture", []) if isinstance(f, dict)]
    b = [f.get("id") for f in here.get("furniture", [])]
    if len(a) != len(b):
        out.append(f"{len(a)} furniture there, {len(b)} asked")
    elif there.get("furniture") != here.get("furniture"):
        other = sorted(set(a) - set(b))
        out.append("other furniture" + (f" ({', '.join(other[:3])} there)" if other else ""))
    rest = sorted(
        k
        for k in set(there) | set(here)
        if k not in ("version", "profile", "furniture") and there.get(k) != here.get(k)
    )
    if rest:
        out.append("other settings: " + ", ".join(rest))
    return out
