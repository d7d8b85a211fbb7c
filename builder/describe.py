"""``python -m builder inspect``: a furniture, its sites and its enumeration counts."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from builder.states import EnumerationConfig, enumerate_states


def report(f, config: EnumerationConfig | None = None) -> dict:
    """Everything ``inspect`` prints, as one JSON-able dict.

    Keys include ``id``, ``class``, ``n_parts``, ``n_sites``, ``counts`` (``complete``,
    ``incomplete``, ``misassembled``, ``misassembled_by_family``, ``total_before_cap``,
    ``total_after_cap``) and ``site_residuals``: for each weld pair, how far its best
    mating sites are apart in the assembled pose (inconsistent sites show up here).
    """
    e = enumerate_states(f, config)
    out = f.summary()
    out["parts"] = [
        {
            "name": p.name,
            "faces": int(len(p.faces)),
            "area_m2": round(p.area, 6),
            "group": int(f.group_of[p.index]),
            "role": f.role_of(p.index),
            "connectors": [s.name for s in f.sites_of(p.index, "connector")],
        }
        for p in f.parts
    ]
    out["counts"] = e.counts
    out["site_residuals"] = e.residuals
    out["source_files"] = len(f.source_files)
    return out


def print_report(r: dict) -> None:

    con = Console()
    con.print(
        f"[bold]{r['id']}[/bold]  class={r['class']}  parts={r['n_parts']}  "
        f"sites={r['n_sites']} (connectors {r['n_connectors']})  seed={r['seed']}"
    )
    t = Table("part", "faces", "area m²", "group", "role", "connectors")
    for p in r["parts"]:
        t.add_row(
            p["name"],
            str(p["faces"]),
            f"{p['area_m2']:.4f}",
            str(p["group"]),
            p["role"],
            ", ".join(p["connectors"]),
        )
    con.print(t)
    con.print("label pairs: " + ", ".join(r["label_pairs"]))
    groups = r["interchangeable"]
    con.print("interchangeable: " + ("; ".join(", ".join(g) for g in groups) if groups else "none"))
    t = Table("weld pair", "best sites", "site distance m", "up cosine")
    for res in r["site_residuals"]:
        t.add_row(
            " - ".join(res["parts"]),
            " / ".join(res["sites"]),
            f"{res['distance']:.4f}",
            f"{res['up_cosine']:.2f}",
        )
    con.print(t)
    c = r["counts"]
    con.print(
        f"states: complete {c['complete']}, incomplete {c['incomplete']}, misassembled "
        f"{c['misassembled']} (kept {c['total_after_cap']} of {c['total_before_cap']} found"
        f"{'' if c['exhaustive'] else ', search bounded'}"
        f"{' by ' + ', '.join(c['bounded_by']) if c.get('bounded_by') else ''})"
    )
    fam = c["misassembled_by_family"]
    con.print("misassembled by family: " + ", ".join(f"{k} {v}" for k, v in fam.items()))
