"""``geomint list``: integrators with their traits, families, suites with their typed parameters."""

from __future__ import annotations

import json

from rich.table import Table

from suites.harness.cli.common import out


def register(sub) -> None:
    p = sub.add_parser("list", help="list integrators (with traits) and suites (with parameters)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=cmd_list)


def _param_json(p) -> dict:
    row = {"default": p.default, "doc": p.doc, "type": p.type.__name__}
    return row | ({"choices": list(p.choices)} if p.choices else {})


def listing() -> dict:
    import suites
    from integrators.registry import FAMILIES, describe, names

    specs = [suites.spec(name) for name in suites.names()]
    return {
        "integrators": [describe(name) for name in names()],
        "suites": [{"name": s.name, "doc": s.doc, "params": {k: _param_json(p) for k, p in s.params.items()},
                    "integrators": list(s.integrators)} for s in specs],
        "families": [{"name": f.name, "doc": f.doc, "varies_nodes": f.varies_nodes} for f in FAMILIES.values()],
    }


def cmd_list(args) -> int:
    data = listing()
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    table = Table(title="integrators")
    for col in ("name", "family", "order", "symplectic", "implicit", "on_group", "varies_nodes"):
        table.add_column(col)
    for row in data["integrators"]:
        table.add_row(*(str(row[c]) for c in row))
    out.print(table)
    out.print("families (any count n): " + "; ".join(f"{f['name']}-<n>: {f['doc']}" for f in data["families"]))
    table = Table(title="suites (--param KEY=VALUE)")
    for col in ("name", "params", "default integrators"):
        table.add_column(col)
    for s in data["suites"]:
        params = "\n".join(f"{k}={v['default']} ({'|'.join(v['choices']) if 'choices' in v else v['type']}; {v['doc']})"
                           for k, v in s["params"].items())
        table.add_row(f"{s['name']}\n[dim]{s['doc']}[/dim]", params or "-", ", ".join(s["integrators"]))
    out.print(table)
    return 0
